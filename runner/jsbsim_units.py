"""The one place where JSBSim's units (feet, slugs, pound-force, knots, inches) become SI.

Nothing else in the project multiplies by 0.3048: import from here.
"""

from __future__ import annotations

M_PER_FT = 0.3048
M_PER_IN = 0.0254
KG_PER_SLUG = 14.59390293720636
N_PER_LBF = 4.4482216152605
MPS_PER_KT = 1852.0 / 3600.0
PA_PER_PSF = 47.88025898033584


def ft_to_m(x):
    """Feet to metres (also ft/s to m/s and ft/s^2 to m/s^2)."""
    return x * M_PER_FT


def m_to_ft(x):
    """Metres to feet."""
    return x / M_PER_FT


def in_to_m(x):
    """Inches to metres."""
    return x * M_PER_IN


def kt_to_mps(x):
    """Knots to m/s."""
    return x * MPS_PER_KT


def mps_to_kt(x):
    """m/s to knots."""
    return x / MPS_PER_KT


def psf_to_pa(x):
    """Pounds per square foot to pascals."""
    return x * PA_PER_PSF


def structural_in_to_body_m(xyz_in, cg_in):
    """A point in JSBSim's structural frame (inches; x aft, y right, z up) to body FRD about the CG (m).

    ``r_b = ((cg_x - x), (y - cg_y), (cg_z - z)) * 0.0254``: forward, right, down from the CG.
    """
    return [
        (cg_in[0] - xyz_in[0]) * M_PER_IN,
        (xyz_in[1] - cg_in[1]) * M_PER_IN,
        (cg_in[2] - xyz_in[2]) * M_PER_IN,
    ]
