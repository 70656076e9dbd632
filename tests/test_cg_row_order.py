"""mps.tools.cg_row_order: every order renumbers the step's own system faithfully, and the
CG on it gives the same pressure to the tolerance."""

import numpy as np
import pytest

from mps.pressure import pcg
from mps.tools import cg_row_order as T
from mps.tools.preconditioner_scaling import droplet_systems


@pytest.fixture(scope="module")
def system():
    _, sys_list = droplet_systems(0.5, systems=1, warmup=60, gap=1, keep_positions=True)
    return sys_list[0]


def test_every_order_is_a_permutation_of_the_rows_and_keeps_the_matrix(system):
    a = T.full_matrix(system).toarray()
    n = a.shape[0]
    assert n > 20
    for name in T.ORDERS:
        o = T.row_order(name, system)
        assert np.array_equal(np.sort(o), np.arange(n)), name
        us, uc, uv, d, b, x0 = T.permuted(system, o)
        u = np.zeros((n, n))
        for m in range(n):
            u[m, uc[us[m]:us[m + 1]]] = uv[us[m]:us[m + 1]]
        assert np.allclose(np.triu(u, 1), u)  # strictly upper, as pcg reads it
        assert np.array_equal(u + u.T + np.diag(d), a[np.ix_(o, o)]), name
        assert np.array_equal(b, system["b"][o]) and np.array_equal(x0, system["x0"][o])


def test_every_order_solves_to_the_same_pressure(system):
    cfg = system["cfg"]
    answers = {}
    for name in T.ORDERS:
        o = T.row_order(name, system)
        us, uc, uv, d, b, x = T.permuted(system, o)
        its = pcg(len(d), us, uc, uv, d, b, x, cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter,
                  np.zeros((8, len(d))))
        assert its > 0, name
        back = np.empty_like(x)
        back[o] = x
        answers[name] = back
    ref = answers["list"]
    for name, x in answers.items():
        assert np.max(np.abs(x - ref)) <= 1e-4 * np.max(np.abs(ref)), name


def test_an_unknown_order_is_refused(system):
    with pytest.raises(ValueError, match="unknown order"):
        T.row_order("by colour", system)


@pytest.mark.parametrize("args,word", [(["--systems", "0"], "systems"), (["--repeats", "0"], "repeats"),
                                       (["--gap", "0"], "gap"), (["--l0", "0"], "l0")])
def test_bad_counts_are_refused_before_any_run(args, word, capsys):
    with pytest.raises(SystemExit) as e:
        T.main(args)
    assert e.value.code == 2 and word in capsys.readouterr().err
