"""Controller-model error (``controller.model_error``): the controller's
link masses, inertias and centres of mass set apart from the plant's by
seeded fractions; the defaults leave the model exact."""

from pathlib import Path

import numpy as np
import pytest

from thor_drake import scenario as sc
from thor_drake.control import model_error as mut
from thor_drake.control.wbc import ControllerModel
from thor_drake.errors import ThorInputError

REPO = Path(__file__).resolve().parent.parent
STAND_DOUBLE = REPO / "diagrams" / "stand_double.yaml"


@pytest.fixture(scope="module")
def exact():
    return ControllerModel()


def _massive_bodies(cm):
    p = cm.plant
    return [p.get_body(b) for b in p.GetBodyIndices(cm.instance)
            if p.get_body(b).default_mass() > 0]


def _central_inertia(body, ctx):
    M = body.CalcSpatialInertiaInBodyFrame(ctx)
    return M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()


def _state(cm):
    x = cm.default_state()
    x[cm.nq + 3:] = 0.1 * np.sin(np.arange(cm.nv - 3))
    return x


def test_mass_error_changes_each_link_within_the_bound_from_the_seed(exact):
    err = mut.ModelError(mass_fraction=0.1, seed=7)
    cm = ControllerModel(model_error=err)
    plant_mass = exact.plant.CalcTotalMass(exact.plant.CreateDefaultContext())
    assert exact.mass == plant_mass
    assert abs(cm.mass - plant_mass) > 1e-6
    bodies = _massive_bodies(cm)
    assert len(bodies) == len(cm.link_errors) > 20
    # The draws of the module docstring, replayed: per link, in body
    # index order, u_m, u_I, a direction and a radius.
    rng = np.random.default_rng(7)
    scales = []
    for body, e in zip(bodies, cm.link_errors):
        u_m = rng.uniform(-1.0, 1.0, 2)[0]
        rng.standard_normal(3)
        rng.uniform()
        scale = body.get_mass(cm.context) / body.default_mass()
        assert e.body == body.name()
        assert scale == pytest.approx(1 + 0.1 * u_m, rel=1e-12)
        assert abs(scale - 1) <= 0.1 + 1e-12
        # No inertia or CoM error asked for: those stay the plant's.
        assert np.allclose(body.CalcSpatialInertiaInBodyFrame(
            cm.context).get_com(), body.default_com(), atol=1e-15)
        assert np.allclose(_central_inertia(body, cm.context),
                           _central_inertia(body, exact.context),
                           rtol=1e-9, atol=1e-15)
        scales.append(scale)
    assert np.std(scales) > 0.02      # spread over the band, not one value
    assert cm.mass == pytest.approx(
        sum(b.get_mass(cm.context) for b in bodies), rel=1e-12)
    # The same seed: the same model; another seed: another.
    again = ControllerModel(model_error=mut.ModelError(mass_fraction=0.1,
                                                       seed=7))
    assert again.link_errors == cm.link_errors
    assert again.mass == cm.mass
    other = ControllerModel(model_error=mut.ModelError(mass_fraction=0.1,
                                                       seed=8))
    assert other.mass != cm.mass


def test_every_context_of_the_model_has_its_parameters(exact):
    from thor_drake.control.wbc import WbcConfig, WbcCore
    from thor_drake.estimation.state_estimator import (KalmanEstimator,
                                                       StateEstimator)

    cm = ControllerModel(model_error=mut.ModelError(
        mass_fraction=0.1, inertia_fraction=0.2, com_offset_m=0.02,
        seed=3))
    x = _state(cm)
    M_err = cm.terms(x).M
    assert not np.allclose(M_err, exact.terms(x).M, rtol=1e-6)
    fresh = cm.new_context()
    cm.plant.SetPositionsAndVelocities(fresh, x)
    assert np.array_equal(cm.plant.CalcMassMatrix(fresh), M_err)
    est = StateEstimator(config=KalmanEstimator(), controller_model=cm)
    cm.plant.SetPositionsAndVelocities(est._ctx, x)
    assert np.array_equal(cm.plant.CalcMassMatrix(est._ctx), M_err)
    core = WbcCore(WbcConfig(), cm)
    assert core.qp.rho_max == pytest.approx(2 * cm.mass * 9.81, rel=1e-3)
    # The inertia and CoM draws, within their bounds.
    bodies = _massive_bodies(cm)
    ratios, offsets = [], []
    for body, e in zip(bodies, cm.link_errors):
        I_err = _central_inertia(body, cm.context)
        I_0 = _central_inertia(body, exact.context)
        k = np.argmax(np.abs(I_0))
        ratios.append(I_err.flat[k] / I_0.flat[k])
        assert np.allclose(I_err, ratios[-1] * I_0, rtol=1e-9, atol=1e-12)
        assert ratios[-1] == pytest.approx(e.inertia_scale, rel=1e-9)
        d = (body.CalcSpatialInertiaInBodyFrame(cm.context).get_com()
             - body.default_com())
        assert np.allclose(d, e.com_offset_m, atol=1e-15)
        offsets.append(np.linalg.norm(d))
    assert max(abs(r - 1) for r in ratios) <= 0.2 + 1e-12
    assert np.std(ratios) > 0.04
    assert max(offsets) <= 0.02 + 1e-15 and min(offsets) > 0


def test_the_default_block_is_the_exact_model(exact):
    cm = ControllerModel(model_error=mut.ModelError(seed=5))
    assert cm.link_errors == [] and cm.mass == exact.mass
    x = _state(cm)
    a, b = cm.terms(x), exact.terms(x)
    for name in ("M", "C", "A", "h", "com", "Jc"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    s = sc.load_scenario(STAND_DOUBLE)
    assert s.controller.model_error == mut.ModelError()


def test_set_reaches_the_block_and_a_sweep_axis_too(tmp_path):
    from thor_drake import sweep

    s = sc.load_scenario(STAND_DOUBLE, overrides=[
        "controller.model_error.mass_fraction=0.1",
        "controller.model_error.seed=12"])
    assert s.controller.model_error == mut.ModelError(mass_fraction=0.1,
                                                      seed=12)
    path = tmp_path / "sweep.yaml"
    path.write_text(f"scenario: {STAND_DOUBLE}\nduration_s: 0\naxes:\n"
                    "  controller.model_error.mass_fraction: [0.0, 0.1]\n")
    plan = sweep.plan_sweep(path)
    assert [c.overrides for c in plan.cases] == [
        {"controller.model_error.mass_fraction": v} for v in (0.0, 0.1)]
    path.write_text(f"scenario: {STAND_DOUBLE}\nduration_s: 0\naxes:\n"
                    "  controller.model_error.mass_fraction: [0.1, 0.6]\n")
    with pytest.raises(ThorInputError,
                       match="controller.model_error.mass_fraction"):
        sweep.plan_sweep(path)


@pytest.mark.parametrize("key, value", [
    ("mass_fraction", "0.5"), ("mass_fraction", "-0.01"),
    ("mass_fraction", ".nan"), ("inertia_fraction", "0.7"),
    ("inertia_fraction", ".inf"), ("com_offset_m", "-0.01"),
    ("com_offset_m", "0.2"), ("seed", "-1")])
def test_bad_values_are_input_errors_naming_the_key(key, value):
    with pytest.raises(ThorInputError,
                       match=rf"controller\.model_error\.{key}"):
        sc.load_scenario(STAND_DOUBLE, overrides=[
            f"controller.model_error.{key}={value}"])


def test_a_stand_with_ten_percent_mass_error_stands():
    """2 s in double support with every link's mass in the controller off
    by up to 10 % (seed 0): THOR does not fall, and the controller's model
    is the one with the error."""
    from thor_drake.run import run

    s = sc.load_scenario(STAND_DOUBLE, overrides=[
        "controller.model_error.mass_fraction=0.1",
        "metrics.settle_time_s=1.0"])
    result = run(scenario=s, duration=2.0)
    m = result.metrics
    wbc = result.built.diagram.GetSubsystemByName("wbc")
    cm = wbc.core.cm
    assert cm.link_errors
    est = result.built.diagram.GetSubsystemByName("state_estimator")
    assert est._cm is cm
    assert abs(cm.mass - ControllerModel().mass) > 0.05
    assert m["fell"] is False
    assert m["sim_time_s"] == pytest.approx(2.0)
