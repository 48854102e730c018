//! The claims of Vanneste et al. that the grid's runs can test: the paper's words, in its
//! order, each with the rule that tests it ([`super::Assertion`]).

use super::Assertion::*;
use super::Claim;

/// The claims of the paper that the grid tests, in the paper's order.
pub(super) const CLAIMS: &[Claim] = &[
    Claim {
        quote: "the agents using the GS perform significantly worse than all the other methods",
        assertion: Worst {
            experiment: "simple-matrix",
            set: &["gs"],
        },
    },
    Claim {
        quote: "the STE method is faster at the beginning of the training",
        assertion: FasterEarly {
            experiment: "simple-matrix",
            method: "ste",
        },
    },
    Claim {
        quote: "It [the STE] reaches a reward close to the maximum reward after only 5k training \
                iterations. The other methods only start improving after 15k",
        assertion: Fastest {
            experiment: "complex-matrix",
            method: "ste",
        },
    },
    Claim {
        quote: "The ST-DRU has an average reward that is 0.072 higher than the DRU",
        assertion: Better {
            experiment: "complex-matrix",
            a: "st-dru",
            b: "dru",
        },
    },
    Claim {
        quote: "the ST-GS has an average reward that is 0.176 higher than the GS",
        assertion: Better {
            experiment: "complex-matrix",
            a: "st-gs",
            b: "gs",
        },
    },
    Claim {
        quote: "the STE is not able to correct the errors that occur. Therefore, it is not able \
                to achieve good results",
        assertion: Fails {
            experiment: "error-correction",
            method: "ste",
        },
    },
    Claim {
        quote: "the DRU and ST-DRU are best suited to deal with environments where communication \
                errors can occur",
        assertion: Best {
            experiment: "error-correction",
            set: &["dru", "st-dru"],
        },
    },
    Claim {
        quote: "This is due to the fact that the (ST-)GS still uses the Gumbel noise during \
                evaluation which results in stochasticity in the output",
        assertion: EvaluationNoise {
            ablation: "gs-evaluation-noise",
            label: "unit.gs_eval_noise=false",
            experiment: Some("error-correction"),
        },
    },
    Claim {
        quote: "[the STE] results in the worst result",
        assertion: Worst {
            experiment: "speaker-listener-dial",
            set: &["ste"],
        },
    },
    Claim {
        quote: "the GS and DRU provide the best results",
        assertion: Best {
            experiment: "speaker-listener-dial",
            set: &["gs", "dru"],
        },
    },
    Claim {
        quote: "COMA-DIAL is able to achieve better results [than the Q-learning DIAL variant]",
        assertion: Algorithm {
            better: "speaker-listener-coma",
            worse: "speaker-listener-dial",
        },
    },
    Claim {
        quote: "The DRU and ST-DRU achieve the best results in this experiment",
        assertion: Best {
            experiment: "speaker-listener-coma",
            set: &["dru", "st-dru"],
        },
    },
    Claim {
        quote: "The GS and ST-GS are not able to match the performance of the DRU and ST-DRU. \
                This is due to the fact that during evaluation the (ST-)GS still uses noise",
        assertion: EvaluationNoise {
            ablation: "gs-evaluation-noise",
            label: "unit.gs_eval_noise=false",
            experiment: Some("speaker-listener-coma"),
        },
    },
    Claim {
        quote: "In the beginning of training we see that the STE learns a lot faster",
        assertion: FasterEarly {
            experiment: "simple-reference-coma",
            method: "ste",
        },
    },
    Claim {
        quote: "the ST-DRU and DRU reach the best performance among all methods",
        assertion: Best {
            experiment: "simple-reference-coma",
            set: &["dru", "st-dru"],
        },
    },
    Claim {
        quote: "The GS and ST-GS achieve the worst results in this environment",
        assertion: Worst {
            experiment: "simple-reference-coma",
            set: &["gs", "st-gs"],
        },
    },
    Claim {
        quote: "The GS and ST-DRU methods perform significantly better than the other methods",
        assertion: Best {
            experiment: "parallel-speaker-listener-coma",
            set: &["gs", "st-dru"],
        },
    },
    Claim {
        quote: "In the parallel speaker listener environment, the GS significantly outperforms \
                the ST-GS",
        assertion: Better {
            experiment: "parallel-speaker-listener-coma",
            a: "gs",
            b: "st-gs",
        },
    },
    Claim {
        quote: "the ST-DRU achieves the best performance of all methods, while the DRU performs \
                the worst",
        assertion: Worst {
            experiment: "parallel-speaker-listener-coma",
            set: &["dru"],
        },
    },
    Claim {
        quote: "in several environments, the GS and ST-GS perform slightly worse than the DRU and \
                ST-DRU",
        assertion: WorseIn {
            set: &["gs", "st-gs"],
            than: &["dru", "st-dru"],
            several: 2,
        },
    },
    Claim {
        quote: "The Gumbel noise used in the GS and ST-GS during evaluation makes the output \
                stochastic which results in mistakes",
        assertion: EvaluationNoise {
            ablation: "gs-evaluation-noise",
            label: "unit.gs_eval_noise=false",
            experiment: None,
        },
    },
    Claim {
        quote: "the ST-DRU is the only method that consistently ranks among the best performing \
                methods",
        assertion: AmongBest {
            method: "st-dru",
            only: true,
        },
    },
    Claim {
        quote: "unlike the other approaches, the ST-DRU did not fail in any of the environments",
        assertion: NeverFails {
            method: "st-dru",
            unlike_others: true,
        },
    },
];
