"""SUMO's actuated and delay-based logics built from a junction's stages."""

import pytest

from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.control.timing import TimingRules
from signalsight.sim.programs import ActuatedParams, DelayBasedParams, write_program

J = Junction(
    (Stage("GGr", 3.0, 1.0, green_s=30.0), Stage("rGG", 3.0, 0.0, green_s=2.0)),
    ConflictMatrix.from_pairs(3, [(0, 2)]),
    name="C",
)


def test_actuated_program_has_the_stages_bounds_and_derived_clearances(tmp_path):
    text = write_program(
        J,
        "actuated",
        TimingRules(amber_s=3.0, all_red_s=0.0),
        ActuatedParams(max_gap_s=2.5),
        tmp_path / "a.xml",
    ).read_text()
    assert 'type="actuated"' in text and '<param key="max-gap" value="2.5"/>' in text
    assert '<phase duration="30" minDur="5" maxDur="60" state="GGr"/>' in text
    assert '<phase duration="3" state="yGr"/>' in text  # link 1 stays green into stage 1
    assert '<phase duration="1" state="rGr"/>' in text  # stage 0's all-red
    assert '<phase duration="5" minDur="5" maxDur="60" state="rGG"/>' in text  # 2 s -> min
    assert '<phase duration="3" state="rGy"/>' in text and text.count("<phase") == 5


def test_delay_based_program_and_bad_parameters(tmp_path):
    text = write_program(
        J, "delay_based", TimingRules(), DelayBasedParams(detector_range_m=60), tmp_path / "d.xml"
    ).read_text()
    assert 'type="delay_based"' in text and 'value="60"' in text
    with pytest.raises(ValueError, match="actuated max_gap_s"):
        ActuatedParams(max_gap_s=-1.0)
    with pytest.raises(ValueError, match="SUMO logic"):
        write_program(J, "static", TimingRules(), ActuatedParams(), tmp_path / "s.xml")
