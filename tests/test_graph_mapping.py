"""neuromap.loihi.graph_mapping: the Loihi fixed-point mapping of an imported network refuses what
Loihi cannot hold."""
from __future__ import annotations

import numpy as np
import pytest

from neuromap.errors import UserError


def _net(scale: float):
    from neuromap.snn.graph import Network, Population, Projection

    one = np.ones(2)
    p = Population("n", "CubaLIF", 2, r=one, tau_syn=one * 0.3, tau_mem=one * 4.0, v_leak=one * 0,
                   v_threshold=one, v_reset=one * 0, w_in=one * 0.3)
    return Network(0.04, 2, [p], [Projection("input", "n", np.array([[1.0, 0.5], [0.25, 2.0]]) * scale)], "n").validate()


@pytest.mark.parametrize("scale, exp", [(1.0, 0), (1e5, 3), (1e6, 7), (1e7, 10), (1e9, 17)])
def test_weight_exponent_within_loihi_or_refused(scale, exp):
    """Weights far above the threshold need a weight exponent; up to Loihi's 7 it is mapped (and
    said in the notes), beyond it lava-fixed is refused naming the node (a larger exponent exists
    only in Lava's CPU simulator, where the 24-bit current then wraps)."""
    from neuromap.loihi.graph_mapping import WEIGHT_EXP_MAX, check_loihi_weights, map_network

    maps = map_network(_net(scale))
    e = maps["n"].weights["input->n"][1]
    assert e == exp
    if e <= WEIGHT_EXP_MAX:
        check_loihi_weights(maps)
        assert (e == 0) == (not maps["n"].notes)
    else:
        assert any("lava-fixed cannot run it" in n for n in maps["n"].notes)
        with pytest.raises(UserError, match=rf"node 'n'.*need weight_exp {e}; Loihi's largest is 7"):
            check_loihi_weights(maps)


def test_lava_fixed_refuses_a_weight_exponent_beyond_loihi_before_starting_lava(monkeypatch):
    from neuromap.snn import graph_lava

    def no_lava(*a, **kw):
        raise AssertionError("a Lava run was started")

    monkeypatch.setattr(graph_lava, "_graph_child", no_lava)
    with pytest.raises(UserError, match="Loihi's largest is 7"):
        graph_lava.run_fixed(np.zeros((5, 2), bool), _net(1e9))
    # the float backends run it (the weights are only numbers there)
    from neuromap.snn.graph import run

    assert run(np.ones((5, 2), bool), _net(1e9)).spikes["n"].any()
