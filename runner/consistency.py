"""Monte Carlo consistency of the attitude covariance across the seeds of one flight.

Every seed of a campaign flies the same JSBSim truth and draws new sensor errors, so the attitude error
of seed ``m`` at time ``t`` splits into a part common to all seeds and a part that is not::

    eps_m(t) = c(t) + r_m(t)

``r`` is what the sensor errors do; ``c`` is what the filter's model gets wrong on this trajectory (its
air-data mean acceleration, its compass model), the same in every seed.  The Monte Carlo NEES averages
``eps^T P^-1 eps`` over seeds and compares it with ``chi2(3 M) / M``: a ``c`` of about one sigma puts it
out of that band however well ``P`` covers ``r``, because averaging over seeds removes ``r``'s spread but
not ``c``.  :func:`monte_carlo_consistency` therefore reports, with the NEES summary, the share of the
error variance that is common to the seeds, per NED axis, estimated without the ``1/M`` bias of the
seed mean: with ``mu(t)`` the mean over seeds and ``v(t)`` their sample variance,
``share = max(sum_t (mu^2 - v / M), 0) / sum_t mean_m eps^2`` (0 for independent errors, 1 for an error
every seed repeats).

The same figures per maneuver kind (:class:`ManeuverConsistency`: every ``level_turn`` of a sortie together,
every ``loop``, ...) say where the sigmas are wrong: the NEES inside the band, and per axis the variance
ratio ``mean eps^2 / mean P`` (above 1: the filter claims too little) and the common share.  A kind whose
NEES sits above the band while its ratios are near 1 is held out by a common error, not by a wrong ``P``.

Per-axis ratios cannot see a ``P`` of the right size and the wrong shape: one that claims a correlation (the
heading error following the north tilt) the errors do not have.  :attr:`ManeuverConsistency.principal_ratio`
takes the ratio along the principal axes of each sample's ``P`` instead, ``mean (v_i^T eps)^2 / lambda_i``
for its smallest, middle and largest eigenvalue: all near 1 for a right ``P``; above 1 along the smallest
and below along the largest when ``P`` claims a combination of the axes is known better than it is.

Two figures say how far one set of seeds decides the NEES figure.  Errors nearly constant over a sortie give
each seed few independent draws: with ``k`` of them its time-mean NEES scatters over the seeds like
``c chi2(3 k) / k`` (``c`` 1 for a consistent filter), with mean ``3 c`` and variance ``6 c^2 / k``, so
:attr:`MonteCarloConsistency.draws_per_seed` is ``2 mean^2 / (3 variance)`` over the seeds (1 for errors
constant over the flight, large for white errors, whatever the size of ``P``).
:attr:`MonteCarloConsistency.frac_inside_by_block` is the share inside the band for each consecutive block
of ``block`` seeds, each against its own band (a 60-seed run: three sets of 20).

What share a *consistent* filter would reach on these errors is :func:`consistent_pass_rate`.  A consistent
filter's ``P`` is its errors' covariance at each time.  The M seeds' errors are taken as draws of a zero-mean
Gaussian process (its covariance over time and axes the seeds' second moment, of rank M); new seeds drawn
from it are whitened per time by that covariance, so that each sample is exactly ``N(0, I)``, and the share
of time the mean NEES of a block of them is inside its band is counted.  The rate is the fraction of drawn
blocks whose share reaches the target.  It depends on how the errors are correlated over time, not on the
filter's ``P`` at all.  Measured on flights 1-3 (paper9_sf and airdata_ins, 2026-12-22):
0.83-0.89 per flight for a target of 0.90 with blocks of 20, from any 20 of 60 seeds as from all 60
(docs/consistency.md).  The draws are Gaussian; the errors' own tails are not in the rate.

A campaign row carries the decimated series of its seed (:func:`consistency_series`: scored samples, one
per ``every_s``), so this works the same for rows computed in another process or on a Dask worker.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from runner.scoring import ErrorSeries, NeesSummary, monte_carlo_nees, nees_bounds

DEG = np.pi / 180.0
AXES_N = ("north", "east", "down")
PRINCIPAL = ("smallest", "middle", "largest")  # principal axes of P, by eigenvalue
#: the off-diagonal entries of P that a series carries (``cov_n``): NE, ND, ED
_OFF = ((0, 1), (0, 2), (1, 2))


def maneuver_kind(segment_name: str) -> str:
    """The maneuver kind of a segment name: ``"12:level_turn"`` -> ``"level_turn"`` (the ``<index>:<type>``
    names of :func:`runner.scenario.segment_name`); a scenario's own label is its own kind."""
    head, sep, tail = segment_name.partition(":")
    return tail if sep and head.strip().isdigit() and tail else segment_name


def consistency_series(err: ErrorSeries, every_s: float = 1.0) -> dict[str, list]:
    """The scored samples of one seed, one per ``every_s`` seconds of the time grid (the first sample at or
    after each multiple of ``every_s``), as lists (JSON-able): ``t_s``, ``nees``, ``eps_n`` (rad), ``var_n``
    (the filter's variance of each axis of ``eps_n``, rad^2), ``kind`` (index into ``kinds``, the sample's
    :func:`maneuver_kind`).

    Samples whose NEES is not finite are kept (as NaN); :func:`monte_carlo_consistency` leaves them out.
    """
    if every_s <= 0:
        raise ValueError(f"every_s must be positive, got {every_s}")
    idx = np.flatnonzero(err.scored)
    if idx.size == 0:
        return {"t_s": [], "nees": [], "eps_n": [], "var_n": [], "kind": [], "kinds": []}
    bins = np.floor(err.t_s[idx] / every_s + 1e-9).astype(np.int64)
    keep = idx[np.r_[True, bins[1:] != bins[:-1]]]
    names = list(err.segment_names)
    segs, inv = np.unique(np.asarray(err.segment)[keep], return_inverse=True)
    seg_kind = [maneuver_kind(names[i]) if 0 <= i < len(names) else "?" for i in segs]
    kinds = sorted(set(seg_kind))
    kind = np.array([kinds.index(k) for k in seg_kind], dtype=int)[inv].tolist()
    out = {"t_s": err.t_s[keep].tolist(), "nees": _digits(err.nees[keep]), "eps_n": _digits(err.eps_n[keep]),
           "var_n": _digits(err.sigma_att_n[keep] ** 2), "kind": kind, "kinds": kinds}
    if err.P_att_n is not None:
        P = np.asarray(err.P_att_n, float)[keep]
        out["cov_n"] = _digits(np.stack([P[:, i, j] for i, j in _OFF], axis=1))
    return out


def _digits(x: np.ndarray, sig: int = 7) -> list:
    """``x`` as (nested) lists of floats rounded to ``sig`` significant digits: a relative change below
    ``5e-7``, far under the statistics' own scatter, that keeps a row's JSON near its size without the
    variances (17 digits are the default)."""
    x = np.asarray(x, float)
    return np.array([float(f"{v:.{sig}g}") for v in x.ravel()]).reshape(x.shape).tolist()


@dataclasses.dataclass
class ManeuverConsistency:
    """The consistency of one maneuver kind: all samples of the flight in segments of that kind.

    Attributes:
        kind: the maneuver kind (:func:`maneuver_kind`).
        n_samples: common time samples of that kind; time_share: their share of the flight's samples.
        frac_inside, frac_above, frac_below: of the Monte Carlo NEES against its band.
        mean_nees: the mean of the Monte Carlo NEES (3 when consistent).
        variance_ratio: per NED axis ``mean eps^2 / mean P`` over seeds and samples (1 when the sigma is
            right on average; above 1 the filter claims too little).
        common_share: per NED axis, as :attr:`MonteCarloConsistency.common_share` over these samples.
        principal_ratio: ``mean (v_i^T eps)^2 / lambda_i`` over seeds and samples along each sample's
            principal axes of ``P`` (``smallest``, ``middle``, ``largest`` eigenvalue; module docstring); NaN
            for series without the covariance's off-diagonal terms.
        principal_sigma_deg: the mean ``sqrt(lambda_i)`` of those axes, deg.
    """

    kind: str
    n_samples: int
    time_share: float
    frac_inside: float
    frac_above: float
    frac_below: float
    mean_nees: float
    variance_ratio: dict[str, float]
    common_share: dict[str, float]
    principal_ratio: dict[str, float] = dataclasses.field(default_factory=lambda: dict.fromkeys(PRINCIPAL, np.nan))
    principal_sigma_deg: dict[str, float] = dataclasses.field(default_factory=lambda: dict.fromkeys(PRINCIPAL, np.nan))


@dataclasses.dataclass
class MonteCarloConsistency:
    """NEES over the seeds and the split of the attitude error into common and per-seed parts.

    Attributes:
        nees: the Monte Carlo NEES summary (:func:`runner.scoring.monte_carlo_nees`).
        n_samples: common time samples used.
        rms_deg: RMS of eps_n per NED axis over seeds and time, deg.
        common_rms_deg: RMS of the common part (bias-corrected, see the module docstring), deg.
        common_share: common variance / total variance per NED axis (0..1).
        common_share_se: its jackknife standard error over the seeds (NaN with two seeds).  When a seed's
            error is nearly constant over the flight (a harmonization residual, an accelerometer bias), the
            flight holds few independent samples of it and the share of 20 seeds scatters by about
            ``sqrt(2) / M`` from one set of seeds to the next: compare shares with this in mind.
        by_maneuver: the same per maneuver kind (:class:`ManeuverConsistency`), largest time share first;
            empty for series without ``var_n`` / ``kind`` (rows of an older campaign).
        seed_nees_sd: the standard deviation over the seeds of each seed's time-mean NEES.
        draws_per_seed: ``2 m^2 / (3 seed_nees_sd^2)`` with ``m`` the mean of the seeds' time-mean NEES: the
            independent draws of the error one seed's flight holds (module docstring; NaN below three seeds).
            An error common to all seeds narrows their spread and so raises it.
        block: seeds per block of ``frac_inside_by_block``; frac_inside_by_block: the NEES share inside its
            band for each whole block of consecutive seeds (empty with fewer than two blocks).
        consistent_pass_rate: :func:`consistent_pass_rate` for ``block`` seeds and a share of 0.90 (NaN below
            ``MIN_SEEDS_PASS_RATE`` seeds, too few to estimate how the errors are correlated).
    """

    nees: NeesSummary
    n_samples: int
    rms_deg: dict[str, float]
    common_rms_deg: dict[str, float]
    common_share: dict[str, float]
    common_share_se: dict[str, float]
    by_maneuver: list[ManeuverConsistency] = dataclasses.field(default_factory=list)
    seed_nees_sd: float = float("nan")
    draws_per_seed: float = float("nan")
    block: int = 20
    frac_inside_by_block: list[float] = dataclasses.field(default_factory=list)
    consistent_pass_rate: float = float("nan")


#: the issue's figure: the Monte Carlo NEES inside its band at least this share of the time
TARGET_INSIDE = 0.90
#: the fewest seeds from which a run reports :func:`consistent_pass_rate`: drawn from fewer, the surrogate's own
#: correlation over time lowers it (white errors: 0.89 from 10 seeds, 0.94 from 20, 0.99 from 60)
MIN_SEEDS_PASS_RATE = 20


def consistent_pass_rate(eps: np.ndarray, block: int = 20, target: float = TARGET_INSIDE, prob: float = 0.95,
                         draws: int = 400, rng: np.random.Generator | None = None) -> float:
    """The probability that a consistent filter, whose errors are correlated over time as ``eps`` are, has
    its Monte Carlo NEES over ``block`` seeds inside the ``prob`` band at least ``target`` of the time (module
    docstring).  ``eps`` (M, N, 3) on a common time grid, M >= 3; ``draws`` blocks drawn with ``rng``
    (seeded: 0 unless given; the rate's own scatter is about ``sqrt(r (1 - r) / draws)``, 0.017 at 0.85).

    A consistent filter's ``P`` is the errors' covariance at each time; the draws are whitened with the
    seeds' second moment per time, so the rate depends on the errors alone, not on the filter's ``P``.
    Times where that moment is singular (every seed's error zero or in one direction) are left out; NaN
    when no time is left.  Drawn from the span of M seeds, the surrogate carries spurious correlation over
    time of order ``1 / sqrt(M)``: for white errors it reads 0.94 from 20 seeds and 0.99 from 60."""
    eps = np.asarray(eps, float)
    m, n = eps.shape[:2]
    if m < 3 or n == 0:
        raise ValueError(f"consistent_pass_rate needs at least 3 seeds and one time, got {m} x {n}")
    if not np.all(np.isfinite(eps)):
        raise ValueError("consistent_pass_rate: the errors must be finite (leave out the times where they are not)")
    _, sv, vt = np.linalg.svd(eps.reshape(m, -1), full_matrices=False)
    rank = sv > 1e-10 * sv[0] if sv[0] > 0 else np.zeros(sv.size, bool)
    if not np.any(rank):
        return float("nan")
    # a draw is z @ basis, z ~ N(0, I_rank): the seeds' second moment over time and axes
    basis = (sv[rank, None] * vt[rank] / np.sqrt(m)).reshape(-1, n, 3)
    c = np.einsum("kti,ktj->tij", basis, basis)  # the seeds' second moment per time, the draws' covariance
    lam, vec = np.linalg.eigh(c)
    ok = lam[:, 0] > 1e-12 * np.maximum(lam[:, 2], np.finfo(float).tiny)
    if not np.any(ok):
        return float("nan")
    basis, lam, vec = basis[:, ok], lam[ok], vec[ok]
    whiten = np.einsum("tij,tj,tkj->tik", vec, 1.0 / np.sqrt(lam), vec)  # c^-1/2: each drawn sample N(0, I)
    lo, hi = nees_bounds(block, 3, prob)
    rng = np.random.default_rng(0) if rng is None else rng
    k, n_ok = basis.shape[:2]
    flat = basis.reshape(k, -1)
    hits = 0
    for _ in range(draws):
        x = (rng.standard_normal((block, k)) @ flat).reshape(block, n_ok, 3)
        x = np.matmul(whiten, x[..., None])[..., 0]
        mean = np.sum(x**2, axis=2).mean(axis=0)
        hits += np.mean((mean >= lo) & (mean <= hi)) >= target
    return hits / draws


def scatter_summary(c: MonteCarloConsistency) -> str:
    """One sentence on how far one set of seeds decides the share inside the band (the console's and the
    report's): the independent draws per seed, each block's share, the rate of a consistent filter."""
    parts = []
    if np.isfinite(c.draws_per_seed):
        parts.append(f"one flight holds about {c.draws_per_seed:.1f} independent draws of each seed's error "
                     f"(its time-mean NEES scatters by {c.seed_nees_sd:.2f} over the seeds)")
    if c.frac_inside_by_block:
        parts.append(f"inside the band per block of {c.block} seeds: "
                     + " / ".join(f"{f:.3f}" for f in c.frac_inside_by_block))
    if np.isfinite(c.consistent_pass_rate):
        parts.append(f"a consistent filter whose errors were correlated over time as these are would be inside "
                     f"at least {100 * TARGET_INSIDE:.0f} % of the time on {100 * c.consistent_pass_rate:.0f} % of "
                     f"sets of {c.block} seeds")
    return "; ".join(parts)


def monte_carlo_consistency(series: Sequence[Mapping[str, list]], prob: float = 0.95,
                            block: int = 20) -> MonteCarloConsistency:
    """Consistency of M >= 2 seeds of one flight from their :func:`consistency_series`; ``block`` seeds per
    set of :attr:`MonteCarloConsistency.frac_inside_by_block` (the issue's sets of 20).

    The seeds are aligned on the sample times they all have (they share the truth's time grid); times where
    any seed's NEES or error is not finite are left out.  Raises ``ValueError`` with fewer than two series
    or no common time.
    """
    if len(series) < 2:
        raise ValueError(f"Monte Carlo consistency needs at least 2 seeds, got {len(series)}")
    times = [np.round(np.asarray(s["t_s"], float), 9) for s in series]
    common = times[0]
    for t in times[1:]:
        common = np.intersect1d(common, t)
    if common.size == 0:
        raise ValueError("Monte Carlo consistency: the seeds share no sample time (not the same flight?)")
    nees = np.empty((len(series), common.size))
    eps = np.empty((len(series), common.size, 3))
    detail = all("var_n" in s and "kind" in s and "kinds" in s for s in series)
    var = np.empty((len(series), common.size, 3)) if detail else None
    with_cov = detail and all("cov_n" in s for s in series)
    cov = np.empty((len(series), common.size, 3, 3)) if with_cov else None
    kind = None
    for m, (s, t) in enumerate(zip(series, times, strict=True)):
        pos = np.searchsorted(t, common)
        nees[m] = np.asarray(s["nees"], float)[pos]
        eps[m] = np.asarray(s["eps_n"], float).reshape(-1, 3)[pos]
        if detail:
            var[m] = np.asarray(s["var_n"], float).reshape(-1, 3)[pos]
            names = np.asarray(s["kinds"], dtype=object)[np.asarray(s["kind"], int)[pos]]
            if kind is None:
                kind = names
            elif not np.array_equal(kind, names):
                raise ValueError("Monte Carlo consistency: the seeds' maneuver segments differ (not the same flight?)")
        if with_cov:  # the variances on the diagonal, the series' off-diagonal terms either side of it
            off = np.asarray(s["cov_n"], float).reshape(-1, 3)[pos]
            cov[m] = var[m][:, :, None] * np.eye(3)
            for c, (i, j) in enumerate(_OFF):
                cov[m][:, i, j] = cov[m][:, j, i] = off[:, c]
    good = np.all(np.isfinite(nees), axis=0) & np.all(np.isfinite(eps), axis=(0, 2))
    if not np.any(good):
        raise ValueError("Monte Carlo consistency: no time where every seed has a finite error and NEES")
    nees, eps = nees[:, good], eps[:, good]
    m = eps.shape[0]
    by_maneuver = _by_maneuver(nees, eps, var[:, good], kind[good], prob,
                               cov[:, good] if with_cov else None) if detail else []
    seed_sd = float(np.std(nees.mean(axis=1), ddof=1)) if m >= 3 else float("nan")
    blocks = [monte_carlo_nees(nees[i:i + block], prob=prob).frac_inside
              for i in range(0, m - block + 1, block)] if block >= 2 and m >= 2 * block else []
    common_var, total, share = _common_split(eps)
    if m >= 3:  # jackknife over the seeds: the share's spread from the seeds drawn
        loo = np.array([_common_split(np.delete(eps, i, axis=0))[2] for i in range(m)])
        share_se = np.sqrt((m - 1) / m * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    else:
        share_se = np.full(3, np.nan)
    return MonteCarloConsistency(
        nees=monte_carlo_nees(nees, prob=prob),
        n_samples=int(good.sum()),
        rms_deg={a: float(np.sqrt(total[i]) / DEG) for i, a in enumerate(AXES_N)},
        common_rms_deg={a: float(np.sqrt(common_var[i]) / DEG) for i, a in enumerate(AXES_N)},
        common_share={a: float(share[i]) for i, a in enumerate(AXES_N)},
        common_share_se={a: float(share_se[i]) for i, a in enumerate(AXES_N)},
        by_maneuver=by_maneuver,
        seed_nees_sd=seed_sd,
        draws_per_seed=2.0 * float(np.mean(nees)) ** 2 / (3.0 * seed_sd**2) if seed_sd > 0 else float("nan"),
        block=int(block),
        frac_inside_by_block=[float(f) for f in blocks],
        consistent_pass_rate=consistent_pass_rate(eps, block)
        if block >= 2 and m >= MIN_SEEDS_PASS_RATE else float("nan"),
    )


def principal_ratios(eps: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ratio, sigma)`` along the principal axes of ``cov`` (..., 3, 3) for errors ``eps`` (..., 3): the
    mean over all samples of ``(v_i^T eps)^2 / lambda_i`` and of ``sqrt(lambda_i)``, smallest eigenvalue first
    (rad).  Samples whose ``cov`` is not positive definite are left out; NaN when none is."""
    C = np.asarray(cov, float).reshape(-1, 3, 3)
    e = np.asarray(eps, float).reshape(-1, 3)
    ok = np.all(np.isfinite(C), axis=(1, 2)) & np.all(np.isfinite(e), axis=1)
    if not np.any(ok):
        return np.full(3, np.nan), np.full(3, np.nan)
    lam, vec = np.linalg.eigh(C[ok])
    pos = np.all(lam > 0.0, axis=1)
    if not np.any(pos):
        return np.full(3, np.nan), np.full(3, np.nan)
    z = np.einsum("nij,ni->nj", vec[pos], e[ok][pos])
    return np.mean(z**2 / lam[pos], axis=0), np.mean(np.sqrt(lam[pos]), axis=0)


def _by_maneuver(nees: np.ndarray, eps: np.ndarray, var: np.ndarray, kind: np.ndarray,
                 prob: float, cov: np.ndarray | None = None) -> list[ManeuverConsistency]:
    """:class:`ManeuverConsistency` per kind from aligned (M, N) NEES, (M, N, 3) errors and variances and the
    (N,) kind of each sample (and the (M, N, 3, 3) covariances, if known); largest time share first."""
    out = []
    n = kind.size
    for k in sorted(set(kind.tolist())):
        sel = kind == k
        summ = monte_carlo_nees(nees[:, sel], prob=prob)
        p = var[:, sel].mean(axis=(0, 1))
        e2 = np.mean(eps[:, sel] ** 2, axis=(0, 1))
        ratio = np.where(p > 0, e2 / np.where(p > 0, p, 1.0), np.nan)
        share = _common_split(eps[:, sel])[2]
        pr, ps = principal_ratios(eps[:, sel], cov[:, sel]) if cov is not None else (np.full(3, np.nan),) * 2
        out.append(ManeuverConsistency(
            kind=str(k), n_samples=int(sel.sum()), time_share=float(sel.sum() / n), frac_inside=summ.frac_inside,
            frac_above=summ.frac_above, frac_below=summ.frac_below, mean_nees=summ.mean_nees,
            variance_ratio={a: float(ratio[i]) for i, a in enumerate(AXES_N)},
            common_share={a: float(share[i]) for i, a in enumerate(AXES_N)},
            principal_ratio={a: float(pr[i]) for i, a in enumerate(PRINCIPAL)},
            principal_sigma_deg={a: float(ps[i] / DEG) for i, a in enumerate(PRINCIPAL)}))
    return sorted(out, key=lambda c: (-c.n_samples, c.kind))


def _common_split(eps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(common variance, total variance, share)`` per axis of errors ``eps`` (M seeds, N times, 3)."""
    m = eps.shape[0]
    mu = eps.mean(axis=0)  # (N, 3)
    var = eps.var(axis=0, ddof=1)
    total = np.mean(eps**2, axis=(0, 1))
    common_var = np.maximum((mu**2 - var / m).mean(axis=0), 0.0)  # clipped after the mean: no bias
    share = np.where(total > 0, common_var / np.where(total > 0, total, 1.0), 0.0)
    return common_var, total, np.minimum(share, 1.0)
