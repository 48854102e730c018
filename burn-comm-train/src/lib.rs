//! burn-comm-train: DIAL and COMA-DIAL trainers, the `burn-comm` CLI and the reproduction of the paper.
