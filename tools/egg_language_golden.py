#!/usr/bin/env python3
"""Write golden values of the language measures from EGG's own code.

    python3 tools/egg_language_golden.py --egg DIR [--out burn-comm/tests/golden/language.json]

DIR is a checkout of facebookresearch/EGG (commit 54eb11c6b4ba3d3171811378f7ad7a117fa93a97
made the committed file). Its `egg/core/language_analysis.py` is loaded unmodified, with
stand-ins for the two EGG modules it imports only for its callbacks (`callbacks.Callback`,
`interaction.Interaction`, whose wandb and rich imports the measures do not need); it needs
numpy, scipy, torch and editdistance. On fixed sets of items drawn with
numpy.random.default_rng(seed) — a compositional language with some symbols replaced at random,
a random language, and a holistic one (one symbol per meaning) over meanings of 3 attributes of
4 values — it writes `TopographicSimilarity.compute_topsim` under each pair of distances
(meanings: hamming on the attribute vectors, cosine on the vectors of values + 1; messages:
hamming and edit), `Disent.posdis` and `Disent.bosdis`. Messages have one length (EGG's
messages are padded tensors; symbol 0 is end-of-sequence).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import types
from pathlib import Path

ATTRIBUTES, VALUES, LENGTH, VOCAB = 3, 4, 4, 6


def load_language_analysis(egg: Path):
    """EGG's language_analysis.py as a module, its callback imports stood in for."""
    for name in ["egg", "egg.core"]:
        package = types.ModuleType(name)
        package.__path__ = []
        sys.modules[name] = package
    callbacks = types.ModuleType("egg.core.callbacks")
    callbacks.Callback = type("Callback", (), {})
    interaction = types.ModuleType("egg.core.interaction")
    interaction.Interaction = type("Interaction", (), {})
    sys.modules["egg.core.callbacks"] = callbacks
    sys.modules["egg.core.interaction"] = interaction
    path = egg / "egg" / "core" / "language_analysis.py"
    spec = importlib.util.spec_from_file_location("egg.core.language_analysis", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def languages(rng) -> dict:
    """Named (attributes, messages) sets, every meaning once, in a shuffled order."""
    import numpy as np

    meanings = np.array(
        [[a, b, c] for a in range(VALUES) for b in range(VALUES) for c in range(VALUES)]
    )
    meanings = meanings[rng.permutation(len(meanings))]
    n = len(meanings)
    # Compositional: attribute i's value v as symbol 1 + v at position i, then an end symbol;
    # a tenth of the symbols replaced by random ones.
    compositional = np.concatenate([1 + meanings, np.zeros((n, 1), dtype=int)], axis=1)
    noise = rng.random(compositional.shape) < 0.1
    compositional[noise] = rng.integers(1, VOCAB, size=noise.sum())
    random_language = rng.integers(0, VOCAB, size=(n, LENGTH))
    # Holistic: each meaning a distinct random message.
    holistic = np.array(
        [[1 + (k // VOCAB ** p) % (VOCAB - 1) for p in range(LENGTH)] for k in rng.permutation(n)]
    )
    return {
        "compositional": (meanings, compositional),
        "random": (meanings, random_language),
        "holistic": (meanings, holistic),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--egg", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("burn-comm/tests/golden/language.json"))
    args = parser.parse_args()
    import numpy as np
    import torch

    la = load_language_analysis(args.egg)
    commit = subprocess.run(
        ["git", "-C", str(args.egg), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip() or "54eb11c6b4ba3d3171811378f7ad7a117fa93a97 (not a git checkout)"
    cases = []
    for name, (meanings, messages) in languages(np.random.default_rng(2020)).items():
        topsim = {}
        for meaning_distance, inputs in [("hamming", meanings), ("cosine", 1.0 + meanings)]:
            for message_distance in ["hamming", "edit"]:
                value = la.TopographicSimilarity.compute_topsim(
                    inputs.astype(float), messages.tolist(), meaning_distance, message_distance
                )
                topsim[f"{meaning_distance}/{message_distance}"] = float(value)
        attributes = torch.tensor(meanings)
        symbols = torch.tensor(messages)
        cases.append(
            {
                "name": name,
                "attributes": meanings.tolist(),
                "cosine_meanings": (1.0 + meanings).tolist(),
                "messages": messages.tolist(),
                "vocab_size": VOCAB,
                "topsim": topsim,
                "posdis": float(la.Disent.posdis(attributes, symbols)),
                "bosdis": float(la.Disent.bosdis(attributes, symbols, VOCAB)),
            }
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "source": "facebookresearch/EGG egg/core/language_analysis.py",
                "commit": commit,
                "cases": cases,
            },
            indent=1,
        )
        + "\n"
    )
    for c in cases:
        print(c["name"], c["topsim"], round(c["posdis"], 6), round(c["bosdis"], 6))


if __name__ == "__main__":
    main()
