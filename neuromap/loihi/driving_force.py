r"""The driving force of the Loihi CUBA mapping: its calibration, and whether the CUBA form fires like the model.

The mapping (:mod:`neuromap.loihi.mapping`) replaces the conductance model's driving force
:math:`E - x` (:math:`E = V_{exc} - V_{rest}`, falling to :math:`E - \theta` at threshold) by a
constant :math:`E_{eff}` and drops the shunting term :math:`-g x`. Both are measured here on
single-frame drives G of a neuron at rest (one frame of summed weights G, then nothing; the
response is followed for the refractory period's steps):

- :func:`min_firing_drive` G*: the smallest G that makes the reference fire;
  :func:`cuba_min_firing_drive` the same for the CUBA form with a given :math:`E_{eff}`;
- :func:`choose_driving_force`: ``"calibrated"`` (default) picks the :math:`E_{eff}` in
  :math:`[E-\theta, E]` for which drives from G* to 8 G* fire at the same step in both forms,
  preferring, among equally good values, the one whose CUBA G* is closest to G*; ``"mid"`` is
  :math:`E - \theta/2`; ``"rest"`` is E; a number is taken as volts.

**The firing check** (:func:`firing_mismatch`). Where :math:`\theta` comes close to E the shunting
term matters: the conductance model's voltage saturates toward :math:`V_{exc}` and needs far more
drive, while the CUBA form, which has no saturation, fires on much weaker drives. No
:math:`E_{eff}` in the calibration's range fixes that, so a mapping whose CUBA G* differs from the
reference's by more than :data:`FIRING_DRIVE_TOLERANCE` (relative) is refused by ``lava-fixed``.
Measured (v_thresh -30.1 mV, 0.1 mV below v_exc, trained by lava-fixed itself): CUBA G* 16.9
against the reference's 99.7, and lava-fixed fired 12 spikes (12/12 movements hit) where numpy,
brian2 and lava fired none. Why 13 %: the gap ``|G*_cuba / G* - 1|`` is 4.5 % on the shipped
default model and 6.2 % on ``hexapod_gait_paper``, at most 10.3 % over every refractory period
Loihi 1 holds (0-63 steps; 2 steps of the paper model), 9.9 % at dt = 0.1 s, 2.7 % on the tests'
model (10 steps). On the tripod recording with the default model's trained weights scaled by 25
factors 0.05-3 (300 reference spikes; integer twin against the numpy reference), v_thresh from -52
to -44.1 mV (gaps 4.5-8.6 %) kept 96-100 % of the spikes within +-1 step (the fixed-point target
of :mod:`neuromap.loihi.accuracy`, 95 %) and dt = 0.1 s (9.9 %) 100 %, while the first larger
gap, 15.9 % (v_thresh -44 mV), kept 84 %, 19.6 % kept 73 %, 23 % 65 % and 32 % 51 %. 13 % lies
between the largest gap of a shipped model (10.3 %) and the smallest gap measured to lose the
target (15.9 %).
"""
from __future__ import annotations

import functools

import numpy as np

from neuromap.config import ModelConfig
from neuromap.errors import UserError

#: the largest relative difference of the CUBA form's single-frame firing drive from the
#: reference's (module docstring: the measurements behind 13 %)
FIRING_DRIVE_TOLERANCE = 0.13


def _window(cfg: ModelConfig) -> int:
    """Steps a single-frame response is followed for: the refractory period (at least 1)."""
    return max(1, cfg.refractory_steps)


def _ref_latency(G: float, cfg: ModelConfig, n: int) -> int | None:
    """Step at which the reference neuron at rest fires after one frame of drive G (None: never)."""
    ag = 1.0 - cfg.dt / cfg.tau_ge
    k_m = cfg.dt / cfg.tau
    E = cfg.v_exc - cfg.v_rest
    th = cfg.v_thresh - cfg.v_rest
    g, x = 0.0, 0.0
    for k in range(n):
        g = g * ag + (G if k == 0 else 0.0)
        x = x + k_m * (-x + g * (E - x))
        if x >= th:
            return k
    return None


def _cuba_response(cfg: ModelConfig, n: int) -> np.ndarray:
    """x[k] of the CUBA form for one frame of unit drive and unit E_eff."""
    ag = 1.0 - cfg.dt / cfg.tau_ge
    am = 1.0 - cfg.dt / cfg.tau
    k_m = cfg.dt / cfg.tau
    out = np.empty(n)
    g, x = 0.0, 0.0
    for k in range(n):
        g = g * ag + (1.0 if k == 0 else 0.0)
        x = x * am + k_m * g
        out[k] = x
    return out


def _cuba_latency(G: float, e_eff: float, resp: np.ndarray, th: float) -> int | None:
    hit = np.flatnonzero(G * e_eff * resp > th)
    return int(hit[0]) if hit.size else None


def min_firing_drive(cfg: ModelConfig, n: int | None = None) -> float:
    """G*: the smallest single-frame drive that makes the reference neuron at rest fire."""
    return _gstar(cfg.dt, cfg.tau, cfg.tau_ge, cfg.v_rest, cfg.v_exc, cfg.v_thresh, n or _window(cfg))


@functools.lru_cache(maxsize=64)
def _gstar(dt, tau, tau_ge, v_rest, v_exc, v_thresh, n) -> float:
    cfg = ModelConfig(dt=dt, tau=tau, tau_ge=tau_ge, v_rest=v_rest, v_exc=v_exc, v_thresh=v_thresh)
    lo, hi = 0.0, 1.0
    while _ref_latency(hi, cfg, n) is None:
        hi *= 2.0
        if hi > 1e9:
            raise UserError("model: no drive makes the neuron fire (check v_thresh, v_exc)")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _ref_latency(mid, cfg, n) is None:
            lo = mid
        else:
            hi = mid
    return hi


def cuba_min_firing_drive(cfg: ModelConfig, e_eff: float) -> float:
    """The CUBA form's G* with driving force ``e_eff`` (V): the drive whose peak reaches threshold."""
    return float((cfg.v_thresh - cfg.v_rest) / (e_eff * _cuba_response(cfg, _window(cfg)).max()))


def firing_mismatch(cfg: ModelConfig, e_eff: float) -> str | None:
    """Why the CUBA form with ``e_eff`` does not fire like the model (one phrase naming both
    drives), or None when its G* is within :data:`FIRING_DRIVE_TOLERANCE` of the reference's."""
    g_ref, g_cuba = min_firing_drive(cfg), cuba_min_firing_drive(cfg, e_eff)
    if abs(g_cuba / g_ref - 1.0) <= FIRING_DRIVE_TOLERANCE:
        return None
    E, th = cfg.v_exc - cfg.v_rest, cfg.v_thresh - cfg.v_rest
    effect = ("fires on drives the model does not fire on" if g_cuba < g_ref else
              "misses spikes the model fires")
    return (f"its CUBA form fires from a single-frame drive of {g_cuba:.3g} (the weights lit in one frame, "
            f"summed), the conductance model only from {g_ref:.3g} ({g_cuba / g_ref:.2f} x; the mapping allows "
            f"{FIRING_DRIVE_TOLERANCE:.0%}): the CUBA form holds the driving force at E_eff = {e_eff:.4g} V and "
            f"drops the shunting term -g (V - V_rest), while the model's V_exc - V falls from {E:.4g} V at rest "
            f"to {E - th:.4g} V at v_thresh = {cfg.v_thresh:g} V ({(E - th) * 1e3:.3g} mV below v_exc), so it {effect}")


def driving_force_table(cfg: ModelConfig, e_eff: float, n_drives: int = 25, span: float = 8.0) -> list[dict]:
    """Latency (steps after the frame) of the reference and of the CUBA form for single-frame
    drives G from G* to span*G* (log-spaced), for the report."""
    n = _window(cfg)
    gstar = min_firing_drive(cfg, n)
    resp = _cuba_response(cfg, n)
    th = cfg.v_thresh - cfg.v_rest
    rows = []
    for G in np.geomspace(gstar, span * gstar, n_drives):
        rows.append({"drive": float(G), "reference_step": _ref_latency(G, cfg, n),
                     "cuba_step": _cuba_latency(G, e_eff, resp, th)})
    return rows


def choose_driving_force(cfg: ModelConfig, driving_force="calibrated") -> float:
    """E_eff in volts (see the module docstring)."""
    E = cfg.v_exc - cfg.v_rest
    th = cfg.v_thresh - cfg.v_rest
    if isinstance(driving_force, (int, float)) and not isinstance(driving_force, bool):
        if not 0 < float(driving_force):
            raise UserError(f"driving force must be positive volts, got {driving_force}")
        return float(driving_force)
    if driving_force == "rest":
        return E
    if driving_force == "mid":
        return E - th / 2.0
    if driving_force != "calibrated":
        raise UserError(f"driving_force must be 'calibrated', 'mid', 'rest' or volts, got {driving_force!r}")
    return _calibrated(cfg.dt, cfg.tau, cfg.tau_ge, cfg.v_rest, cfg.v_exc, cfg.v_thresh, cfg.refractory_steps)


@functools.lru_cache(maxsize=32)
def _calibrated(dt, tau, tau_ge, v_rest, v_exc, v_thresh, n_ref) -> float:
    cfg = ModelConfig(dt=dt, tau=tau, tau_ge=tau_ge, v_rest=v_rest, v_exc=v_exc, v_thresh=v_thresh,
                      refractory=n_ref * dt)
    E = v_exc - v_rest
    th = v_thresh - v_rest
    n = max(1, n_ref)
    gstar = min_firing_drive(cfg, n)
    resp = _cuba_response(cfg, n)
    drives = np.geomspace(gstar, 8.0 * gstar, 49)
    ref = np.array([-1 if (r := _ref_latency(G, cfg, n)) is None else r for G in drives])
    es = np.linspace(E - th, E, 401)
    above = drives[None, :, None] * es[:, None, None] * resp[None, None, :] > th   # (e, G, k)
    lat = np.where(above.any(axis=2), above.argmax(axis=2), -1)
    mism = (lat != ref[None, :]).sum(axis=1)
    gcuba = th / (es * resp.max())
    key = mism + np.abs(gcuba - gstar) / gstar / 1e3     # mismatches first, then G* closeness
    return float(es[int(np.argmin(key))])
