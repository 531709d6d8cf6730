"""Benchmark cases of the fuzzy core: the paper's F-hat, batched small systems, type reduction.

Each case is ``(name, fn, n_inner)`` (one call of fn = n_inner operations); a case with a peer
(the same work done by pyit2fls) is a dict with ``peer=(name, fn, n_inner)`` so the runner times
both in the same run.
"""

from __future__ import annotations

import numpy as np

from fmu_controller.approximator import AdaptiveFuzzySystem
from fmu_controller.bank import BankSystem, FuzzyBank
from fmu_controller.membership import gaussian_partition
from fmu_controller.rulebase import GridRuleBase
from fmu_controller.type_reduction import EXACT_METHODS, type_reduce, type_reduce_ends

HALF_PI = np.pi / 2


def _fhat_bank():
    parts = tuple(gaussian_partition(HALF_PI) for _ in range(4))
    bank = FuzzyBank([BankSystem("F", (0, 1, 2, 3), parts, 2, (0.0, 0.0))])
    rng = np.random.default_rng(0)
    theta = rng.normal(size=bank.theta0.shape)
    x = np.array([0.3, -0.7, 0.2, 1.1])
    bank.evaluate(x, theta)  # the controller calls it every period: warm start as in use
    return lambda: bank.evaluate(x, theta)


def _fhat_reference():
    rb = GridRuleBase([gaussian_partition(HALF_PI) for _ in range(4)])
    afs = AdaptiveFuzzySystem(rb, 2, np.random.default_rng(0).normal(size=(2, 81)))
    x = np.array([0.3, -0.7, 0.2, 1.1])
    return lambda: afs.evaluate(x)


def _fhat_pyit2fls():
    """The same F-hat in pyit2fls: an IT2 TSK system, constant consequents, KM, two outputs."""
    from pyit2fls import IT2TSK, IT2FS_Gaussian_UncertStd, KM_algorithm, max_s_norm, product_t_norm

    domain = np.linspace(-HALF_PI, HALF_PI, 101)
    r = HALF_PI
    sets = [IT2FS_Gaussian_UncertStd(domain, [c, 0.4 * r, 0.2 * r, 1.0]) for c in (-r, 0.0, r)]
    tsk = IT2TSK(product_t_norm, max_s_norm)
    tsk.algorithm = KM_algorithm  # its C EIASC backend is wrong (DESIGN.md)
    names = ["q1", "q2", "dq1", "dq2"]
    for n in names:
        tsk.add_input_variable(n)
    tsk.add_output_variable("f1")
    tsk.add_output_variable("f2")
    theta = np.random.default_rng(0).normal(size=(2, 81))
    for j, idx in enumerate(np.ndindex(3, 3, 3, 3)):
        zero = dict.fromkeys(names, 0.0)
        tsk.add_rule([(n, sets[i]) for n, i in zip(names, idx)],
                     [("f1", {"const": theta[0, j], **zero}),
                      ("f2", {"const": theta[1, j], **zero})])
    inputs = dict(zip(names, [0.3, -0.7, 0.2, 1.1]))
    return lambda: tsk.evaluate(inputs)


def _batched(n_rules_side: int):
    """B = 4 systems over a grid of ``n_rules_side`` inputs of 3 sets, firing shared."""
    d = {9: 2, 3: 1}[n_rules_side]
    parts = tuple(gaussian_partition(HALF_PI) for _ in range(d))
    bank = FuzzyBank([BankSystem("G", tuple(range(d)), parts, 4, (2.0, 0.0, 0.0, 6.0))])
    theta = bank.theta0 + np.random.default_rng(1).normal(size=bank.theta0.shape) * 0.1
    x = np.array([0.3, -0.7])[:d]
    bank.evaluate(x, theta)
    return lambda: bank.evaluate(x, theta)


def _type_reduce(method: str):
    rng = np.random.default_rng(2)
    wu = rng.random(81)
    wl = wu * rng.uniform(0.3, 0.9, 81)
    th = rng.normal(size=(2, 81))
    return lambda: type_reduce(wl, wu, th, method)


def iteration_counts() -> dict:
    """Median iteration counts of KM, EKM and EIASC over random 81-rule problems."""
    rng = np.random.default_rng(3)
    counts = {m: [] for m in ("km", "ekm", "eiasc")}
    for _ in range(200):
        wu = rng.random(81)
        wl = wu * rng.uniform(0.3, 0.9, 81)
        th = rng.normal(size=81)
        for m in counts:
            counts[m].append(type_reduce_ends(wl, wu, th, m)[2])
    return {m: float(np.median(v)) for m, v in counts.items()}


def cases():
    out = [
        {"name": "F-hat 81 rules x 2 outputs: firing+KM+xi (FuzzyBank)", "fn": _fhat_bank(),
         "n_inner": 1,
         "peer": ("pyit2fls IT2TSK, KM, same F-hat", _fhat_pyit2fls(), 1)},
        ("F-hat 81 rules x 2 outputs (AdaptiveFuzzySystem, cold KM)", _fhat_reference(), 1),
        ("B=4 outputs of a 9-rule system (G-hat)", _batched(9), 1),
        ("B=4 outputs of a 3-rule system", _batched(3), 1),
    ]
    out += [(f"type_reduce 81 rules x 2, method={m}", _type_reduce(m), 1)
            for m in EXACT_METHODS + ("nt", "bmm")]
    return out
