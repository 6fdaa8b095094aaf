"""The string options as enums (FlowCutoff, Conventions): the strings users pass keep working
and compare equal to the members, a bad one is refused once with the choices listed."""

import json

import pytest

from casvoice.cli import main
from casvoice.coupled_model import CoupledModel
from casvoice.engines import simulate
from casvoice.engines.reference import simulate_reference
from casvoice.errors import ParameterError
from casvoice.parameters import Conventions, FlowCutoff, GlottisParameters


def test_members_are_the_strings_users_pass():
    assert FlowCutoff.EPS == "eps" and FlowCutoff("zero") is FlowCutoff.ZERO
    assert f"{FlowCutoff.ZERO}" == str(FlowCutoff.ZERO) == "zero"  # names of compiled functions
    assert json.dumps({"c": Conventions.REFERENCE}) == '{"c": "reference"}'
    assert {"eps": 1}[FlowCutoff.EPS] == 1  # the same hash: cache keys are unchanged
    assert FlowCutoff.values() == ("eps", "zero") and Conventions.values() == ("spec", "reference")


def test_a_run_keeps_the_member_and_refuses_another_string():
    sim = simulate("glottis", duration=0.001, flow_cutoff="zero")
    assert sim.flow_cutoff is FlowCutoff.ZERO
    assert simulate("glottis", duration=0.001).flow_cutoff is FlowCutoff.EPS
    with pytest.raises(ParameterError, match=r"flow_cutoff must be one of 'eps' \(.*\), 'zero'"
                                             r" \(.*dW1 <= 0.*\); got 'epsilon'"):
        simulate("glottis", duration=0.001, flow_cutoff="epsilon")
    with pytest.raises(ParameterError, match="not implemented in the accurate scheme"):
        simulate("glottis", duration=0.001, scheme="accurate", flow_cutoff=FlowCutoff.ZERO)
    # the oracle takes the same names (and no longer reads any other string as "zero")
    ref = simulate_reference(GlottisParameters(), 1e-4, flow_cutoff="zero")
    assert ref.flow_cutoff is FlowCutoff.ZERO
    with pytest.raises(ParameterError, match="flow_cutoff must be one of"):
        simulate_reference(GlottisParameters(), 1e-4, flow_cutoff="none")


def test_coupled_model_conventions_become_members():
    model = CoupledModel(conventions="reference")
    assert model.conventions is Conventions.REFERENCE and model.reference
    assert model.flow_cutoff is FlowCutoff.ZERO and model.flow_cutoff == "zero"
    spec = model.with_(conventions="spec")
    assert spec.conventions is Conventions.SPEC and spec.flow_cutoff is FlowCutoff.EPS
    assert spec.pc_gain() == 1.0
    # the MATLAB code's gain, whether named by a string or by the member
    by_string = spec.with_(pc_coupling="reference")
    assert by_string.pc_coupling is Conventions.REFERENCE
    assert by_string.pc_gain() == spec.with_(pc_coupling=Conventions.REFERENCE).pc_gain() != 1.0
    for name in ("conventions", "pc_coupling"):
        with pytest.raises(ParameterError,
                           match=rf"{name} must be one of 'spec' \(.*\), 'reference' \(.*\); "
                                 "got 'matlab'"):
            CoupledModel(**{name: "matlab"})


def test_the_cli_offers_the_members(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--flow-cutoff", "never"])
    err = capsys.readouterr().err
    assert "'eps'" in err and "'zero'" in err
    with pytest.raises(SystemExit):
        main(["simulate", "--conventions", "matlab"])
    err = capsys.readouterr().err
    assert "'spec'" in err and "'reference'" in err
