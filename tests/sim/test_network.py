import pytest
import sumolib

from signalsight.sim.network import JUNCTION_ID, build_two_ring_network


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    return build_two_ring_network(tmp_path_factory.mktemp("net"))


@pytest.mark.reference
def test_ring_lengths_match_the_paper_within_1_percent(network):
    left_ccw, left_cw, right_ccw, right_cw = network.loop_lengths_m
    for length in (left_ccw, left_cw):
        assert length == pytest.approx(3040.0, rel=0.01)
    for length in (right_ccw, right_cw):
        assert length == pytest.approx(3200.0, rel=0.01)


def test_one_signalised_junction_and_a_bridge(network):
    net = sumolib.net.readNet(str(network.net_file))
    assert [t.getID() for t in net.getTrafficLights()] == [JUNCTION_ID]
    # the second crossing (380, 760) has no node: the rings pass over each other there
    assert all(
        abs(n.getCoord()[0] - 380) > 1 or abs(n.getCoord()[1] - 760) > 1 for n in net.getNodes()
    )
    j = net.getNode(JUNCTION_ID)
    assert len(j.getIncoming()) == 4 and len(j.getOutgoing()) == 4


def test_only_straight_on_movements_one_lane_each_way(network):
    net = sumolib.net.readNet(str(network.net_file))
    for edge in net.getEdges():
        assert edge.getLaneNumber() == 1
        assert edge.getSpeed() == pytest.approx(60 / 3.6, abs=1e-3)
        for conns in edge.getOutgoing().values():
            for c in conns:
                assert c.getDirection() in ("s", "l", "r")  # corners turn, never U-turn
    j = net.getNode(JUNCTION_ID)
    assert {c.getDirection() for c in j.getConnections()} == {"s"}
    assert {a.road for a in network.approaches} == {0, 1}
