"""Rotating weeding tools over flat ground: cycloid tine rotors and C-type cut-out discs.

Frames (STYLE.md section 4): the top view of the ground in the machine frame, x forward (the
direction of travel), y left; the crop row is the line y = 0 and the tool axis is abeam the origin
at t = 0. A tine (or a direction fixed in a disc) at angle theta points along (sin theta,
cos theta) from the axis: theta is measured from +y towards +x, and spin omega > 0 turns it
clockwise seen from above.

Tine k of N has theta_k(t) = omega t + phase + 2 pi k / N and its tip is at

    x = v t + R sin(theta),   y = axis_lateral + R cos(theta),

which is Zhang 2025 eq. (25), x = (v / omega) theta + R sin(theta), written with time. With the
speed ratio lambda = v / (omega R) (Zhang's lambda) the path is the trochoid x / R = lambda theta +
sin theta: on the +y side (theta = 0) a tip moves forward at v + omega R, on the -y side
(theta = pi) at v - omega R, i.e. backwards when lambda < 1, which draws a loop. The loop exists
iff lambda < 1.

Zhang's eqs. (18)-(24) and (29) are garbled in the seed text; the loop quantities here are derived
from eq. (25) directly (see each docstring). A C-type disc (Li 2015 sec. 2.1, Fig. 2) is a disc of
radius R with a pie-shaped cut-out; its rim traces the same trochoid, so the trochoid functions
take either tool (a disc counts as one tine).

All functions are pure ``jax.numpy``; jit-, vmap- and grad-safe (the sampled models run as
``eqx.filter_jit`` cores, so eager calls compile once). Parameters are scalars per tool; use
``jax.vmap`` over stacked tools for batches. ``check_rotor`` / ``check_disc`` validate eagerly
at the edges (rig loader, CLI).

This module is the public face; the code lives in private modules, one concept each:
``_blade_tools`` (the parameter classes and their validation), ``_blade_trochoid`` (exact
trochoid forms), ``_blade_clearance`` (sampled stem clearance and swept band), ``_blade_smooth``
(smooth forms for design by gradient), ``_blade_disc`` (the C-type disc), over the helpers of
``_trochoid`` (tip kinematics, distances, 1-D minimisers).
"""

from ._blade_clearance import stem_clearance_m as stem_clearance_m
from ._blade_clearance import swept_band_fraction as swept_band_fraction
from ._blade_disc import disc_best_phase_rad as disc_best_phase_rad
from ._blade_disc import disc_signed_distance_m as disc_signed_distance_m
from ._blade_disc import disc_stem_clearance_m as disc_stem_clearance_m
from ._blade_smooth import stem_clearance_smooth_m as stem_clearance_smooth_m
from ._blade_smooth import swept_band_fraction_smooth as swept_band_fraction_smooth
from ._blade_tools import CutoutDisc as CutoutDisc
from ._blade_tools import RotatingTool as RotatingTool
from ._blade_tools import TineRotor as TineRotor
from ._blade_tools import ToolDrive as ToolDrive
from ._blade_tools import check_disc as check_disc
from ._blade_tools import check_rotor as check_rotor
from ._blade_trochoid import advance_per_rev_m as advance_per_rev_m
from ._blade_trochoid import advance_per_tine_m as advance_per_tine_m
from ._blade_trochoid import has_loop as has_loop
from ._blade_trochoid import loop_depth_m as loop_depth_m
from ._blade_trochoid import loop_length_m as loop_length_m
from ._blade_trochoid import self_intersection_half_angle_rad as self_intersection_half_angle_rad
from ._blade_trochoid import self_intersection_rad as self_intersection_rad
from ._blade_trochoid import speed_ratio as speed_ratio
from ._blade_trochoid import spin_for_plant_spacing as spin_for_plant_spacing
from ._blade_trochoid import theta_max_rad as theta_max_rad
from ._blade_trochoid import tine_tip_positions as tine_tip_positions
