"""The tine control law set up for one rig and compiled ahead of time, and the plans it returns.

:class:`TineLaw` holds the law's constants (from the rig's [blade], [field] and [travel]), builds
the clearance table and compiles the plan and the record-clearance functions at
:meth:`TineLaw.compile` (fixed shapes: ``stems`` pass slots with a mask, ``ring`` command
entries). A plan is dispatched in one tick and collected in the next (:meth:`TineLaw.dispatch`,
:meth:`TineLaw.collect`): JAX runs it while the loop waits for the tick, and the controller uses
it from the next tick on, for which it was planned.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from bisect import bisect_right
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from wdopt import _jax_cache
from wdopt._numeric import scalar
from wdopt.models import TineRotor
from wdopt.models import blade as bl
from wdopt.runtime.controllers import _tines_law as law

if TYPE_CHECKING:
    from wdopt.rigs import Rig

TWO_PI = 2.0 * math.pi
# Compiled laws of this process: (consts, plan, record) by TineLaw._key.
_COMPILED: dict[tuple[Any, ...], tuple[Any, Any, Any]] = {}


@dataclass(frozen=True)
class LawSettings:
    """Sizes and tuning of the law (the controller's options).

    Attributes:
        stems: pass slots of a plan (stems planned at once).
        phase_bins: pass-phase bins per tine pitch.
        spin_levels: spin levels of the DP.
        damage_scale_m: sigma of the stage cost exp(-clearance / sigma), metres.
        spin_margin: the plan keeps this fraction inside the drive's spin range (the commanded
            spin is scaled by the measured / planned speed).
        accel_margin: the plan keeps this fraction below the drive's acceleration.
        lambda_bins, lateral_bins: table size in lambda and lateral offset.
        lateral_max_m: the table covers stems this far either side of the tine axis.
        reach_m: a tip farther than this from a stem does not matter (sets the pass window).
        window_samples: samples over a stem's pass window.
        ring: command entries kept for the pass clearances (ticks).
        table_samples: time samples per tine of :func:`wdopt.models.blade.stem_clearance_m`.
    """

    stems: int = 6
    phase_bins: int = 64
    spin_levels: int = 6
    damage_scale_m: float = 0.003
    spin_margin: float = 0.015
    accel_margin: float = 0.03
    lambda_bins: int = 16
    lateral_bins: int = 5
    lateral_max_m: float = 0.04
    reach_m: float = 0.1
    window_samples: int = 192
    ring: int = 256
    table_samples: int = 128


@dataclass(frozen=True)
class Profile:
    """A plan as the controller follows it: the spin profile against the axis distance.

    Attributes:
        d_start_m: axis distance of plan time 0.
        speed_m_per_s: the speed it was planned for (distance = d_start + speed * tau).
        offset_rad: added to the law's phases (the start phase's whole turns).
        seg_t, seg_phi, seg_w, seg_acc: the segments (:class:`_tines_law.Plan`), as lists.
        stem_ids, pass_d_m, clearance_m, pass_w, required_w: per planned stem.
        finite: every number of the plan is finite.
    """

    d_start_m: float
    speed_m_per_s: float
    offset_rad: float
    seg_t: list[float]
    seg_phi: list[float]
    seg_w: list[float]
    seg_acc: list[float]
    stem_ids: list[int]
    pass_d_m: list[float]
    clearance_m: list[float]
    pass_w: list[float]
    required_w: list[float]
    finite: bool

    def at(self, d_m: float) -> tuple[float, float]:
        """(phase, spin) planned for axis distance d_m; spin in plan time (rad/s)."""
        t = (d_m - self.d_start_m) / self.speed_m_per_s
        k = max(bisect_right(self.seg_t, t) - 1, 0)
        dt = t - self.seg_t[k]
        acc = self.seg_acc[k]
        phi = self.offset_rad + self.seg_phi[k] + self.seg_w[k] * dt + 0.5 * acc * dt * dt
        return phi, self.seg_w[k] + acc * dt


class TineLaw:
    """The law of :mod:`._tines_law` for one rig (module docstring).

    Args:
        rig: the rig (a TineRotor [blade] with a drive spin range and acceleration, a [field]
            stem radius (default 8 mm) and [travel] speeds).
        settings: :class:`LawSettings`.
    """

    def __init__(self, rig: Rig, settings: LawSettings) -> None:
        rotor = rig.blade
        if not isinstance(rotor, TineRotor):
            raise ValueError(f"{rig.source}: the tine controller needs a [blade] of tines")
        d = rotor.drive
        if d is None or d.spin_min_rad_per_s is None or d.spin_max_rad_per_s is None:
            raise ValueError(f"{rig.source}: [blade] needs spin_min and spin_max (the drive's "
                             "range) for the tine controller")  # fmt: skip
        if d.accel_rad_per_s2 is None:
            raise ValueError(f"{rig.source}: [blade] needs spin_accel for the tine controller")
        self.rotor = rotor
        self.settings = s = settings
        self.spin_min = scalar(d.spin_min_rad_per_s)
        self.spin_max = scalar(d.spin_max_rad_per_s)
        self.accel = scalar(d.accel_rad_per_s2)
        self.nominal_spin = scalar(rotor.spin_rad_per_s)
        f = rig.field
        self.stem_radius_m = 0.008 if f.stem_radius_m is None else scalar(f.stem_radius_m)
        tr = rig.travel
        v = scalar(tr.speed_m_per_s)
        self.speed_min = v if tr.speed_min_m_per_s is None else scalar(tr.speed_min_m_per_s)
        self.speed_max = v if tr.speed_max_m_per_s is None else scalar(tr.speed_max_m_per_s)
        self.radius_m = scalar(rotor.radius_m)
        self.window_m = self.radius_m + s.reach_m
        self.lo = self.spin_min * (1.0 + s.spin_margin)
        self.hi = self.spin_max * (1.0 - s.spin_margin)
        self._plan_fn: Any = None
        self._dtype = np.dtype(float)
        self._record_fn: Any = None
        self.consts: law.LawConsts | None = None

    # -- start-up -------------------------------------------------------------------------------
    def _key(self, dtype: Any) -> tuple[Any, ...]:
        """Everything the compiled law depends on."""
        r = self.rotor
        numbers = (self.radius_m, scalar(r.tine_width_m), scalar(r.axis_lateral_m),
                   self.spin_min, self.spin_max, self.accel, self.nominal_spin,
                   self.stem_radius_m, self.speed_min, self.speed_max)  # fmt: skip
        return (r.tine_count, numbers, self.settings, str(dtype))

    def compile(self) -> None:
        """Build the clearance table and compile the plan and record functions.

        Compiled once per process for the same rig numbers and settings (a replay or a second
        run reuses them); the table is also kept on disk beside JAX's compilation cache.
        """
        dtype = jnp.zeros(()).dtype
        key = self._key(dtype)
        if key not in _COMPILED:
            _COMPILED[key] = self._build(dtype, key)
        self.consts, self._plan_fn, self._record_fn = _COMPILED[key]
        self._dtype = np.dtype(dtype)  # inputs go to the executables as numpy arrays
        self._window = np.linspace(-1.0, 1.0, self.settings.window_samples) * self.window_m

    def _build(self, dtype: Any, key: tuple[Any, ...]) -> tuple[Any, Any, Any]:
        s, r = self.settings, self.rotor
        lam0, dlam = law.lambda_grid(self.speed_min, self.speed_max, self.spin_min,
                                     self.spin_max, self.radius_m, s.lambda_bins)  # fmt: skip
        ys = np.linspace(-s.lateral_max_m, s.lateral_max_m, s.lateral_bins)
        table = jnp.asarray(self._table(lam0, dlam, ys, dtype, key), dtype)
        as_a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
        c = law.LawConsts(
            rotor=r, table=table, lam0=as_a(lam0), dlam=as_a(dlam), y0=as_a(ys[0]),
            dy=as_a(ys[1] - ys[0]),
            spins=jnp.linspace(self.lo, self.hi, s.spin_levels, dtype=dtype),
            accel=as_a(self.accel * (1.0 - s.accel_margin)), lo=as_a(self.lo), hi=as_a(self.hi),
            tail_spin=as_a(min(max(self.nominal_spin, self.lo), self.hi)),
            sigma=as_a(s.damage_scale_m), reach=as_a(s.reach_m),
            stem_clear=as_a(self.stem_radius_m + 0.5 * scalar(r.tine_width_m)),
        )  # fmt: skip
        k, n = s.stems, r.tine_count

        def plan_fn(x: jax.Array) -> tuple[law.Plan, jax.Array]:
            tau, y = x[3 : 3 + k], x[3 + k : 3 + 2 * k]
            valid, spacing = x[3 + 2 * k : 3 + 3 * k] > 0.5, x[3 + 3 * k :]
            p = law.plan(c, x[0], x[1], x[2], tau, y, valid, window_samples=s.window_samples)
            required = bl.spin_for_plant_spacing(x[2], jnp.where(spacing > 0, spacing, 1.0), n)
            return p, jnp.where(spacing > 0, required, jnp.nan)

        def record_fn(x: jax.Array) -> jax.Array:
            return law.record_clearance(c, x[:-1], x[-1])

        plan_c = jax.jit(plan_fn).lower(jnp.zeros(3 + 4 * k, dtype)).compile()
        record_c = jax.jit(record_fn).lower(jnp.zeros(s.window_samples + 1, dtype)).compile()
        # First calls run here, not in the first ticks.
        x = np.zeros(3 + 4 * k)
        x[1:4], x[3 + 2 * k] = (self.lo, self.speed_min, 0.5), 1.0
        jax.block_until_ready(plan_c(jnp.asarray(x, dtype)))
        jax.block_until_ready(record_c(jnp.zeros(s.window_samples + 1, dtype)))
        return c, plan_c, record_c

    def _table(self, lam0: float, dlam: float, ys: np.ndarray, dtype: Any,
               key: tuple[Any, ...]) -> np.ndarray:  # fmt: skip
        """The clearance table (:func:`_tines_law.clearance_table`), from disk when cached."""
        s, r = self.settings, self.rotor
        digest = hashlib.sha256(repr((key, lam0, dlam, jax.__version__)).encode()).hexdigest()
        path = _jax_cache.cache_dir().parent / f"tines_table_{digest[:24]}.npy"
        if path.is_file():
            try:
                table = np.load(path)
                if table.shape == (s.lambda_bins, s.phase_bins, s.lateral_bins):
                    return table
            except (OSError, ValueError):
                pass  # unreadable: build it again
        lam = jnp.asarray(lam0 + dlam * np.arange(s.lambda_bins), dtype)
        phases = jnp.asarray(np.arange(s.phase_bins) * TWO_PI / (r.tine_count * s.phase_bins),
                             dtype)  # fmt: skip

        def table_fn(lam: jax.Array, phases: jax.Array, ys: jax.Array) -> jax.Array:
            return law.clearance_table(r, lam, phases, ys, self.stem_radius_m,
                                       samples=s.table_samples)  # fmt: skip

        ys_a = jnp.asarray(ys, dtype)
        table = np.asarray(jax.jit(table_fn).lower(lam, phases, ys_a).compile()(lam, phases, ys_a))
        try:  # write then rename: a reader sees no file or a whole one
            path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy.tmp")
            with os.fdopen(fd, "wb") as fh:
                np.save(fh, table)
            os.replace(tmp, path)
        except OSError:
            pass  # no cache: build it next time too
        return table

    # -- per plan ---------------------------------------------------------------------------------
    def dispatch(
        self,
        *,
        d_start_m: float,
        phase_rad: float,
        spin_rad_per_s: float,
        speed_m_per_s: float,
        stems: list[tuple[int, float, float, float]],
    ) -> tuple[Any, dict[str, Any]]:
        """Start planning from (phase, spin) at axis distance d_start_m for ``stems``.

        Args:
            d_start_m, phase_rad, spin_rad_per_s: the start state (the spin is clipped into the
                planned range).
            speed_m_per_s: the forward speed (> 0).
            stems: (id, world x, y, spacing to the previous stem or 0) of at most ``stems`` stems
                in x order, each passing a short interval after the previous one.

        Returns:
            the running computation and what :meth:`collect` needs.
        """
        k = self.settings.stems
        x = np.zeros(3 + 4 * k)
        offset = TWO_PI * math.floor(phase_rad / TWO_PI)
        x[0] = phase_rad - offset
        x[1] = min(max(spin_rad_per_s, self.lo), self.hi)
        x[2] = speed_m_per_s
        for i, (_, sx, sy, spacing) in enumerate(stems[:k]):
            x[3 + i] = (sx - d_start_m) / speed_m_per_s
            x[3 + k + i] = sy
            x[3 + 2 * k + i] = 1.0
            x[3 + 3 * k + i] = spacing
        meta = {"d_start_m": d_start_m, "speed_m_per_s": speed_m_per_s, "offset_rad": offset,
                "stems": stems[:k]}  # fmt: skip
        return self._plan_fn(x.astype(self._dtype)), meta

    def collect(self, running: Any, meta: dict[str, Any]) -> Profile:
        """Wait for a dispatched plan and return it as a :class:`Profile`."""
        p, required = running
        arrays = [np.asarray(a) for a in (p.seg_t, p.seg_phi, p.seg_w, p.seg_acc)]
        n = len(meta["stems"])
        clearance, pass_w = np.asarray(p.clearance)[:n], np.asarray(p.pass_w)[:n]
        req = np.asarray(required)[:n]
        finite = all(bool(np.isfinite(a).all()) for a in (*arrays, clearance, pass_w))
        finite = finite and bool(np.isfinite(np.asarray(p.cost)))
        v, d0 = meta["speed_m_per_s"], meta["d_start_m"]
        seg_t, seg_phi, seg_w, seg_acc = (a.tolist() for a in arrays)
        return Profile(
            d_start_m=d0, speed_m_per_s=v, offset_rad=meta["offset_rad"], seg_t=seg_t,
            seg_phi=seg_phi, seg_w=seg_w, seg_acc=seg_acc,
            stem_ids=[s[0] for s in meta["stems"]], pass_d_m=[s[1] for s in meta["stems"]],
            clearance_m=clearance.tolist(), pass_w=pass_w.tolist(), required_w=req.tolist(),
            finite=finite,
        )  # fmt: skip

    def record_clearance(self, d_rel: np.ndarray, phase: np.ndarray, ok: np.ndarray,
                         y_m: float) -> Any:  # fmt: skip
        """Start computing a stem's clearance from the commands sent; None (clearance unknown)
        unless phase commands cover its pass window. ``float()`` of the result waits for it.

        Args:
            d_rel: axis distance each command was meant for, relative to the stem, increasing, m.
            phase: the commanded phase, continuous where ``ok``, rad.
            ok: 1 where a phase command was in force, else 0.
            y_m: the stem's lateral offset, metres.
        """
        w = self._window
        covered = np.interp(w, d_rel, ok, left=0.0, right=0.0)
        if not bool(np.all(covered > 1.0 - 1e-9)):
            return None
        x = np.append(np.interp(w, d_rel, phase), y_m).astype(self._dtype)
        return self._record_fn(x)
