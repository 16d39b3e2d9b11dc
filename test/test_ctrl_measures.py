"""Singularity measures: definitions, unit invariance, and the (non-)planar start pose."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jem_controller.measures import compute_measures, row_normalised, sigma_ratio
from jem_controller.quantities import QuantityEvaluator, default_model, initial_configuration
from jem_description.model import estimate_urdf_path, load_model


@pytest.fixture(scope="module")
def evaluator() -> QuantityEvaluator:
    return QuantityEvaluator(default_model())


def random_quantities(evaluator, n=5, seed=11):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield evaluator.evaluate(rng.uniform(-np.pi, np.pi, 12), rng.normal(size=12) * 0.1)


def test_measures_match_their_plain_definitions(evaluator):
    for Q in random_quantities(evaluator):
        m = compute_measures(Q, det_a_start=2.0)
        A = np.vstack([Q.J_m, Q.H_Mm])
        N_J = np.eye(9) - np.linalg.pinv(Q.J_m) @ Q.J_m
        assert m.det_a == pytest.approx(np.linalg.det(A), rel=1e-9)
        assert m.det_a_relative == pytest.approx(abs(np.linalg.det(A)) / 2.0, rel=1e-9)
        assert m.det_a_rownorm == pytest.approx(abs(np.linalg.det(row_normalised(A))), rel=1e-9)
        assert 0.0 <= m.det_a_rownorm <= 1.0  # Hadamard's inequality
        assert m.a_sigma_ratio == pytest.approx(sigma_ratio(row_normalised(A)), rel=1e-9)
        assert m.vs_sigma_ratio == pytest.approx(
            sigma_ratio(row_normalised(Q.H_Mm @ N_J)), rel=1e-7
        )
        assert m.hmm_sigma_ratio == pytest.approx(sigma_ratio(row_normalised(Q.H_Mm)), rel=1e-9)
        assert m.jm_sigma_ratio == pytest.approx(sigma_ratio(Q.J_m), rel=1e-9)
        A_x = np.vstack([Q.J_m, Q.H_bm[1:]])
        assert m.ax_sigma_ratio == pytest.approx(sigma_ratio(row_normalised(A_x)), rel=1e-9)


def test_normalised_measures_do_not_depend_on_units(evaluator):
    """Inertia in g m^2 instead of kg m^2: raw det A scales by 1000^3, the rest does not move."""
    Q = next(random_quantities(evaluator, n=1))
    Q_g = dataclasses.replace(Q, H_Mm=Q.H_Mm * 1000.0)
    m, m_g = compute_measures(Q), compute_measures(Q_g)
    assert m_g.det_a == pytest.approx(m.det_a * 1e9, rel=1e-9)
    for name in ("det_a_rownorm", "a_sigma_ratio", "vs_sigma_ratio", "hmm_sigma_ratio"):
        assert getattr(m_g, name) == pytest.approx(getattr(m, name), rel=1e-7)
    assert np.isnan(m.det_a_relative)  # no start value given


def _in_plane_z7_model(tmp_path):
    """The public estimate with the z6-z7 displacement in the arm's plane (the first estimate)."""
    text = estimate_urdf_path().read_text()
    origin = '<origin xyz="0.75 0.1 0" rpy="0 0 0"/>'  # j7, docs/model.md
    assert text.count(origin) == 1
    text = text.replace(origin, '<origin xyz="0.75 0 0.1" rpy="0 0 0"/>')
    path = tmp_path / "in_plane_z7.urdf"
    path.write_text(text)
    return load_model(path)


def test_in_plane_z6_z7_offset_makes_det_a_blind_at_the_start_pose(evaluator, tmp_path):
    """With every pitch axis parallel and the z6-z7 offset in the same plane, q0 is planar:
    [J_m; H_Mm] is singular by structure (docs/singularity-study.md), raw det A is rounding
    noise. The public estimate and the default model displace z7 out of that plane, so det A
    carries information (here on the default), while J_m is well conditioned in both.
    """
    planar = QuantityEvaluator(_in_plane_z7_model(tmp_path))
    m_planar = compute_measures(planar.evaluate(initial_configuration(), np.zeros(12)))
    assert m_planar.a_sigma_ratio < 1e-12 and m_planar.det_a_rownorm < 1e-12
    m0 = compute_measures(evaluator.evaluate(initial_configuration(), np.zeros(12)))
    assert m0.a_sigma_ratio > 1e-7 and m0.vs_sigma_ratio > 1e-7
    for m in (m_planar, m0):
        assert m.jm_sigma_ratio > 0.03 and m.ax_sigma_ratio > 1e-3
    for Q in random_quantities(evaluator, n=3):
        assert compute_measures(Q).a_sigma_ratio > 1e-9  # generic poses are not singular
