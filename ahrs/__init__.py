"""ahrs: the navigation core of ahrs-testbed (pure computation: numpy and numba, no I/O).

Conventions, stated once for the whole project
----------------------------------------------
Frames
    ``n``  local geodetic North-East-Down (NED) at the aircraft position.
    ``b``  aircraft body, Forward-Right-Down (FRD), origin at the centre of gravity.
    ``e``  Earth-centred Earth-fixed (ECEF, WGS84).
    ``i``  Earth-centred inertial (coincides with ``e`` at the epoch of a run).
    A vector ``v_n`` is resolved in ``n``.  ``C_nb`` is the direction-cosine matrix that maps
    ``b`` to ``n``: ``v_n = C_nb @ v_b``.  ``omega_ib_b`` is the angular rate of ``b`` relative
    to ``i``, resolved in ``b``.
Quaternions
    Hamilton algebra, scalar first ``(w, x, y, z)``, named by direction like matrices:
    ``q_nb`` rotates ``b`` to ``n`` (``v_n = q_nb * v_b * conj(q_nb)``, ``C_nb = dcm(q_nb)``).
    Propagation with a body rate is right-multiplication: ``q_nb(t+dt) = q_nb(t) * exp(theta_nb_b / 2)``.
    scipy and Rerun use scalar-last ``(x, y, z, w)``: convert only with
    :func:`ahrs.rotations.quat_to_xyzw` / :func:`ahrs.rotations.quat_from_xyzw`.
Euler angles
    ZYX (heading, then pitch, then roll): ``C_nb = Rz(heading) @ Ry(pitch) @ Rx(roll)``.
    They travel as named fields (:class:`ahrs.rotations.Euler`), never as a bare triple.
Units
    SI and radians inside.  A unit suffix appears only on non-SI values and at boundaries
    (``alt_ft``, ``heading_deg``, ``arw_deg_rthr``).  JSBSim's feet, slugs and pound-force are
    converted in :mod:`runner.jsbsim_units` and nowhere else.
Time series
    Structs of arrays: ``t_s`` of shape (N,) plus (N, 3) / (N, 4) arrays.  Random numbers come
    from an explicit seeded :class:`numpy.random.Generator`.
"""
