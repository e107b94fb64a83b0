"""The one layout facility (core/layout.py): offsets generated from declarations."""
import numpy as np
import pytest

from rehab_envs.core.layout import LOG_M_BLOCK, Entry, Layout, LogLayout


def test_offsets_follow_the_declaration_and_sizes_resolve():
    lay = Layout((Entry("a", 1), Entry("v", "m", "N"), Entry("b", 2)), m=3)
    assert lay.size == 6 and lay.offset("v") == 1 and lay.slice("b") == slice(4, 6)
    assert lay.index().b == 4
    np.testing.assert_array_equal(lay.pack({"a": 1, "v": [2, 3, 4], "b": [5, 6]}),
                                  [1, 2, 3, 4, 5, 6])
    with pytest.raises(ValueError, match="missing"):
        lay.pack({"a": 1, "v": [2, 3, 4]})
    with pytest.raises(ValueError, match="needs 3 values"):
        lay.pack({"a": 1, "v": [2, 3], "b": [5, 6]})
    with pytest.raises(ValueError, match="pass m="):
        Layout((Entry("v", "m"),))
    with pytest.raises(ValueError, match="duplicate"):
        Layout((Entry("a", 1), Entry("a", 2)))


def test_the_log_blocks_used_by_block_stats_are_the_log_layout():
    for m in (1, 2, 3, 4):
        sl = LogLayout(m=m, n_u=5, n_cdiag=2, n_pdiag=1).slices()
        for name, k in LOG_M_BLOCK._asdict().items():
            assert sl[name] == slice(1 + k * m, 1 + (k + 1) * m)


def test_uhp_parameter_offsets_are_generated_with_the_documented_numbers():
    """The offsets the UHP kernels and the reproduction read (plant_p length 62)."""
    from rehab_envs.plants import uhp as U
    assert (U._P_IM, U._P_BM, U._P_FC, U._P_BETA, U._P_RP1, U._P_K, U._P_L0, U._P_L) == \
        (0, 2, 4, 6, 8, 10, 11, 16)
    assert (U._P_G, U._P_TLIM, U._P_WN, U._P_ZETA, U._P_DT, U._P_FCOMP, U._P_LEN) == \
        (52, 53, 54, 55, 56, 61, 62)
    p = U.UHP().param_array()
    assert p.shape == (62,) and p[U._P_G] == 9.81 and p[U._P_DT] == 0.001
