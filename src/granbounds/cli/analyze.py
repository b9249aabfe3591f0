"""``granbounds analyze FILE``: exact moduli and the bounds, as a table or JSON."""

from __future__ import annotations

import json
import math
import sys

from ..analysis.moduli import ESTIMATES, analyze
from ..core.contact_laws import LAWS
from ..core.files import atomic_write_text
from ..errors import GranboundsError
from ..network.solve import METHODS
from . import CommandError, display_path
from ._inputs import (
    add_input_arguments,
    check_outputs,
    check_solver,
    load_input,
    resolve_positionals,
    stiffness_sources,
)
from ._laws import add_law_arguments, check_law_arguments
from ._progress import add_quiet_argument, reporter_from_args

DEFAULT_KN = 1.0
#: --gap also reports the 2- and 3-ring neighbourhood bounds up to this many particles
RINGS_MAX_PARTICLES = 200_000
RINGS_MAX_PARTICLES_3D = 50_000
DEFAULT_LAMBDA = 0.5


def add_parser(sub):
    p = sub.add_parser(
        "analyze",
        help="exact moduli and the uniform and local-adjustment bounds of an assembly",
        description="Exact effective moduli K, G_pure, G_simple, G of a bonded assembly "
        "(any format: .npz, LAMMPS, YADE, CSV) and the uniform-strain, uniform-stress and "
        "local-adjustment bounds.",
    )
    add_input_arguments(p)
    p.add_argument("--kn", type=float, help="normal contact stiffness (default: file, else 1)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--kt", type=float, help="tangential contact stiffness (default: file, else lambda kn)"
    )
    g.add_argument(
        "--lambda",
        dest="lam",
        type=float,
        help="stiffness ratio kt/kn (default: file, else 0.5)",
    )
    p.add_argument(
        "--json", metavar="PATH", help="write the results as JSON to PATH ('-': standard output)"
    )
    p.add_argument("--solver", choices=METHODS, default="auto", help="sparse solver back end")
    d = p.add_mutually_exclusive_group()
    d.add_argument(
        "--dual-exact",
        dest="dual_exact",
        action="store_true",
        default=None,
        help="also solve the polygon network exactly and report the duality error "
        "(default up to 250,000 particles)",
    )
    d.add_argument(
        "--no-dual-exact",
        dest="dual_exact",
        action="store_false",
        help="take exact_stress from the inverse stiffness tensor (duality) instead",
    )
    p.add_argument(
        "--k-omega",
        dest="k_omega",
        type=float,
        metavar="KW",
        help="couple stiffness of rotating particles (eq. 6; 'inf' = non-rotating with the "
        "global rotation free); absent: non-rotating particles",
    )
    add_contact_point_argument(p)
    p.add_argument(
        "--gap",
        type=float,
        metavar="G",
        help="also certify the moduli by conjugate gradients until the relative gap between "
        "rigorous upper and lower bounds is below G (e.g. 1e-3; default: the paper's "
        "estimates only); with --k-omega KW > 0 (2D or 3D) the bounds of the rotating "
        "particles",
    )
    p.add_argument(
        "--no-prestress",
        dest="prestress",
        action="store_false",
        help="leave the geometric stiffness of the file's contact forces (fn) out: the "
        "springs alone, as for an unloaded assembly (default: included where there are "
        "forces)",
    )
    law = add_law_arguments(
        p, LAWS, "contact laws (stiffness and force from the overlaps of the file)",
        "compute kn, kt and fn of every contact from its overlap r_p + r_q - |l|: harmonic "
        "soft spheres, frictionless hertz, hertz-mindlin (3D, Mindlin's no-slip kt), or "
        "linear (the file's springs; the default, unless the file's meta names a law)",
    )  # fmt: skip
    law.add_argument(
        "--density",
        type=float,
        metavar="RHO",
        help="grain density: also print the wave speeds Vp, Vs (bulk density phi RHO)",
    )
    p.add_argument(
        "--allow-unbalanced",
        action="store_true",
        help="analyse contact forces out of balance by more than 1e-3 of the mean force "
        "(default: refused; moduli of a state out of equilibrium are not defined)",
    )
    add_quiet_argument(p)
    p.set_defaults(run=run)


def add_contact_point_argument(p):
    """``--contact-point``, for the commands that take a couple stiffness."""
    from ..network.particles import CONTACT_POINTS

    p.add_argument(
        "--contact-point",
        dest="contact_point",
        choices=CONTACT_POINTS,
        default=CONTACT_POINTS[0],
        help="with rotating particles, the one point where both particles of a bond act: "
        "radius-ratio x_p + R_p/(R_p + R_q) l, or mid-gap x_p + (R_p - delta/2) n, the "
        "middle of the gap or overlap delta (YADE's ScGeom; use it to reproduce YADE); "
        "the same for touching particles",
    )


def resolve_stiffness(args, assembly, file_has_kn, file_has_kt):
    """kn, kt from the command line, else the file, else kn = 1 and lambda = 0.5."""
    for name in ("kn", "kt", "lam"):
        v = getattr(args, name)
        if v is not None and not v == v:  # NaN
            raise CommandError(f"--{'lambda' if name == 'lam' else name} must be a number")
    if args.kn is not None and args.kn <= 0:
        raise CommandError(f"--kn must be > 0, got {args.kn}")
    if args.kt is not None and args.kt < 0:
        raise CommandError(f"--kt must be >= 0, got {args.kt}")
    if args.lam is not None and args.lam < 0:
        raise CommandError(f"--lambda must be >= 0, got {args.lam}")
    kn = args.kn if args.kn is not None else (assembly.kn if file_has_kn else DEFAULT_KN)
    if args.kt is not None:
        kt = args.kt
    elif args.lam is not None:
        kt = args.lam * kn
    elif file_has_kt and args.kn is None:
        kt = assembly.kt
    else:
        kt = DEFAULT_LAMBDA * kn if not file_has_kt else assembly.kt
    return kn, kt


def resolve_law(args, assembly):
    """The contact law to apply: ``--contact-law``, else the one the file's meta names
    (unless ``--kn``, ``--kt`` or ``--lambda`` set the springs, or the file holds forces);
    None for the file's own springs and forces (``linear``)."""
    from ..core.contact_laws import ContactLawError, contact_law, law_from_meta

    name, params = check_law_arguments(args, assembly.dim)
    springs_given = any(getattr(args, k) is not None for k in ("kn", "kt", "lam"))
    if name is not None and name != "linear":
        if springs_given:
            raise CommandError(
                f"--contact-law {name} sets kn and kt from the overlaps: drop --kn, --kt "
                "and --lambda"
            )
        return contact_law(name, **params)
    if name == "linear" or springs_given or assembly.fn is not None:
        # a file with forces holds the state its law gave (granbounds generate --pressure
        # stores kn, kt and fn balanced to round-off): the meta law is its record
        return None
    try:
        law = law_from_meta(assembly.meta)
    except ContactLawError as exc:
        raise CommandError(f"the file's meta: {exc}") from None
    return None if law is None or law.name == "linear" else law


def _recorded_law(assembly):
    """The law a file's meta records (None if none, or not a granbounds record)."""
    from ..core.contact_laws import ContactLawError, law_from_meta

    try:
        return law_from_meta(assembly.meta)
    except ContactLawError:
        return None


def apply_law_to_input(law, assembly):
    """The assembly with the law's springs and forces, and where they came from."""
    from ..core.contact_laws import apply_law

    law.check_dimension(assembly.dim)
    out, state = apply_law(assembly, law)
    params = ", ".join(f"{k} {v:g}" for k, v in law.parameters().items())
    note = f"contact law {law.name} ({params}) on the overlaps"
    if state.n_open:
        note += f"; {state.n_open} open contact(s) (no overlap) dropped"
    if out.n_contacts == 0:
        raise CommandError(f"no contact of the file overlaps: the {law.name} law gives none")
    return out, note


def central_springs_alone(assembly, kn, solver):
    """What ``kt = 0`` gives, the network of a file's central-spring bonds alone (what LAMMPS
    simulates with ``bond_style harmonic``): floppy (its zero-energy modes) or rigid (its
    exact K and G, and the zero-stiffness strains of a mechanism).  One more exact solve."""
    from ..errors import FloppyNetworkError

    try:
        res = analyze(assembly, kn=kn, kt=0.0, solver=solver, dual_exact=False)
    except FloppyNetworkError as exc:
        return {"floppy": True, "floppy_modes": exc.n_floppy, "at_least": exc.at_least}
    except GranboundsError as exc:
        return {"floppy": None, "note": " ".join(str(exc).split())}
    out = {"floppy": False, **{k: res.moduli[k].exact_strain for k in ("K", "G")}}
    out["zero_stiffness_strains"] = res.diagnostics.get("zero_stiffness_strains", 0)
    out["particles_removed"] = len(res.diagnostics.get("floppy_particles_removed", []))
    return out


def _central_line(style, c):
    head = f"  kt = 0 (bond style {style} alone, as LAMMPS runs it): "
    if c["floppy"] is None:
        return head + f"not decided ({c['note']})"
    if c["floppy"]:
        n = f"{'at least ' if c['at_least'] else ''}{c['floppy_modes']}"
        return head + f"floppy, {n} zero-energy mode(s): the moduli above need the assumed kt"
    line = head + f"rigid, exact_strain K {c['K']:.6g}, G {c['G']:.6g}"
    if c["zero_stiffness_strains"]:
        line += f", with {c['zero_stiffness_strains']} zero-stiffness strain(s)"
    if c["particles_removed"]:
        line += f" ({c['particles_removed']} particle(s) held by kt alone removed)"
    return line


def input_report(loaded, sources):
    """The ``diagnostics.input`` entry of the JSON: files read, stiffness origins, warnings."""
    return {
        "format": loaded.fmt,
        "files": [display_path(f) for f in loaded.files],
        "stiffness_from": sources,
        "warnings": list(loaded.warnings),
    }


def run(args):
    resolve_positionals(args)
    check_solver(args.solver)
    check_outputs(args, [args.json])
    loaded = load_input(args)
    assembly = loaded.assembly
    law = resolve_law(args, assembly)
    if law is None:
        kn, kt = resolve_stiffness(args, assembly, loaded.has_kn, loaded.has_kt)
        sources = stiffness_sources(args, loaded)
    else:
        assembly, law_note = apply_law_to_input(law, assembly)
        kn = kt = None
        sources = {"kn": law_note, "kt": law_note}
    if args.density is not None and not (math.isfinite(args.density) and args.density > 0):
        raise CommandError(f"--density must be > 0, got {args.density}")
    if args.k_omega is not None and not args.k_omega >= 0:
        raise CommandError(f"--k-omega must be >= 0 (or inf), got {args.k_omega}")
    if args.gap is not None and not 0 < args.gap < 1:
        raise CommandError(f"--gap must lie in (0, 1), got {args.gap}")
    if args.k_omega is not None and args.gap is not None and not args.k_omega > 0:
        raise CommandError(
            f"--gap with --k-omega needs KW > 0, got {args.k_omega} (at k_omega = 0 no "
            "couple-carrying field has a finite complementary energy: no lower bound)"
        )
    certified = None
    report = reporter_from_args(args)
    task = report.task(f"analysing {assembly.n_particles} particles")
    dual_exact = args.dual_exact
    if args.k_omega is not None and dual_exact is None:
        dual_exact = True
    result = analyze(
        assembly, kn=kn, kt=kt, solver=args.solver, dual_exact=dual_exact, k_omega=args.k_omega,
        prestress=args.prestress, allow_unbalanced=args.allow_unbalanced,
        contact_point=args.contact_point,
    )  # fmt: skip
    task.close()
    medium_law = law if law is not None else _recorded_law(assembly)
    if medium_law is not None:
        from ..analysis.effective_medium import medium_report

        radius = float(assembly.r.mean())
        medium = medium_report(result, medium_law, radius, args.density, assembly.solid_fraction)
        if medium is not None:
            result.diagnostics["effective_medium"] = medium
    if args.density is not None and "effective_medium" not in result.diagnostics:
        raise CommandError(
            "--density goes with a packing of Hertz spheres under load (--contact-law "
            "hertz or hertz-mindlin, or a file that records one)"
        )
    if args.gap is not None:
        from ..analysis.bounds import certified_bounds

        rings = ()
        if args.k_omega is None:
            # the neighbourhood (ring) bounds cost more than the whole CG run on large
            # networks; report them where they are cheap
            rings = (2, 3) if assembly.n_particles <= RINGS_MAX_PARTICLES else ()
            if assembly.dim == 3:  # 3D rings hold ~10x more particles: the 2-ring only
                rings = (2,) if assembly.n_particles <= RINGS_MAX_PARTICLES_3D else ()
        with report.task(f"certifying to gap {args.gap:g}", unit="CG iterations") as cg:
            certified = certified_bounds(
                assembly, gap=args.gap, kn=kn, kt=kt, rings=rings, callback=cg_progress(cg),
                k_omega=args.k_omega, solver=args.solver, prestress=args.prestress,
                allow_unbalanced=args.allow_unbalanced, contact_point=args.contact_point,
            )  # fmt: skip
    task.close()
    central = loaded.stiffness_from.get("central_springs")
    if central and law is None and args.kt is None and args.lam is None:
        with report.task("the central springs alone (kt = 0)"):
            kt_zero = central_springs_alone(assembly, kn, args.solver)
        result.diagnostics["central_springs_at_kt_0"] = {"bond_style": central, **kt_zero}
    if args.json:
        text = json.dumps(json_document(args, result, loaded, sources, certified), indent=2)
        if args.json == "-":
            sys.stdout.write(text + "\n")
            return 0
        atomic_write_text(args.json, text + "\n")
    thickness = None
    if assembly.dim == 2 and "thickness" in assembly.meta:  # read from a LAMMPS file's cell
        from ..exchange.dump import meta_thickness

        thickness = meta_thickness(assembly.meta)
    print(
        format_table(
            result, args.file, certified=certified, stiffness_from=sources, thickness=thickness
        )
    )
    return 0


def json_document(args, result, loaded, sources, certified=None):
    """The ``--json`` document: the analysis, the file, how it was read, certified bounds."""
    doc = result.to_json()
    doc["file"] = display_path(args.file)
    doc["diagnostics"] = {**doc["diagnostics"], "input": input_report(loaded, sources)}
    if args.k_omega is not None:
        doc["k_omega"] = args.k_omega
    if certified is not None:
        cj = certified.to_json()
        for name, values in cj["moduli"].items():
            if name in doc["moduli"]:
                doc["moduli"][name].update(values)
        doc["certified"] = {k: v for k, v in cj.items() if k != "moduli"}
    return doc


def cg_progress(task):
    """``certified_bounds`` callback: one unit of ``task`` per CG iteration, gaps as status."""

    def callback(iteration, record):
        gaps = " ".join(
            f"{k} {v['gap']:.1e}" for k, v in record.items() if isinstance(v, dict) and "gap" in v
        )
        task.set_status(f"gap {gaps}")
        task.update(iteration - task.done)

    return callback


CERTIFIED_ROWS = (
    "certified_upper",
    "local_upper_k3",
    "local_upper_k2",
    "local_lower_k2",
    "local_lower_k3",
    "certified_lower",
)


#: width of a number column, the space before it included
COLUMN = 13

#: what the numbers of the table are, printed under it, by dimension of the assembly
UNITS_NOTE = {
    2: (
        "  moduli in the units of kn: force per length, as every 2D stress "
        "(sigma = (1/A) sum f l);",
        "  a 3D code's moduli are force per area: divide these by its out-of-plane thickness "
        "(for a",
        "  one-layer slab, the cell's size in z) to compare.",
    ),
    3: (
        "  moduli in the units of kn per unit length of the positions: force per area, as "
        "every 3D",
        "  stress (sigma = (1/V) sum f l).",
    ),
}


def number_format(values):
    """Fixed point (``0.618626``) where every value allows it, else scientific for all.

    Fixed point with six decimals keeps at least four significant digits from 0.01 up to
    10^5; outside, every number of the table is written as ``6.186260e+07`` so that the
    columns line up and never run together.
    """
    finite = [abs(v) for v in values if v is not None]
    if all(0.01 <= v < 1e5 for v in finite):
        return ".6f"
    return ".6e"


def _prestress_lines(ps):
    """The contact forces of a prestressed analysis: pressure, balance, wave moduli,
    stability."""
    lines = [
        f"  contact forces: pressure {ps['pressure']:.4g} (compression +), out of balance by "
        f"{ps['force_imbalance']:.1e} of the mean force; their geometric stiffness "
        "-fn/|l| (I - nn) is in the moduli (--no-prestress: the springs alone)",
        f"  wave moduli (stress-strain, rho v^2): K_wave {ps['K_wave']:.6g}   G_wave "
        f"{ps['G_wave']:.6g}",
    ]
    if ps.get("warning"):
        lines.append(f"  warning: {ps['warning']}")
    if ps["unstable"]:
        lines.append(f"  UNSTABLE: {ps['note'].removeprefix('the packing is unstable: ')}")
    return lines


def _medium_lines(m):
    """Walton/Digby next to the exact moduli, and the wave speeds."""
    lines = [
        f"  effective-medium theory ({m['theory']}; z {m['z']:.3f}, phi {m['phi']:.4f}, mean "
        f"force {m['mean_force']:.4g}): K {m['K']:.4g}, G {m['G_no_slip']:.4g} (no slip), "
        f"{m['G_frictionless']:.4g} (frictionless); exact / EMT: K "
        f"{m['exact_over_emt']['K']:.3f}, G {m['exact_over_emt']['G']:.3f}"
    ]
    if "exact_speeds" in m:

        def speeds(v):
            return "   ".join(
                f"{k} {'-' if x is None else format(x, '.5g')}" for k, x in v.items()
            )

        lines.append(
            f"  wave speeds (bulk density {m['bulk_density']:.5g}): exact (wave moduli) "
            f"{speeds(m['exact_speeds'])};  EMT {speeds(m['emt_speeds'])}"
        )
    return lines


def _cell(value, missing, fmt):
    """One number of the table, right-aligned in its column, always after a space."""
    return f" {missing:>{COLUMN - 1}}" if value is None else f" {value:>{COLUMN - 1}{fmt}}"


def _certified_lines(result, certified, fmt):
    """The certified rows of the table and the lines that say how they were reached."""
    lines = [""]
    for est in CERTIFIED_ROWS:
        row = f"  {est:<16}"
        for key in result.moduli:
            row += _cell(certified.moduli.get(key, {}).get(est), "-", fmt)
        lines.append(row)
    gaps = "   ".join(
        f"{k} {certified.moduli[k]['gap']:.3g}"
        + ("" if certified.diagnostics["target_met"][k] else " (target NOT met)")
        for k in result.moduli
        if k in certified.moduli
    )
    state = "reached" if certified.converged else "NOT reached"
    lines.append(
        f"  certified gap (target {certified.gap_target:g}, {state} after "
        f"{certified.iterations} CG iterations): {gaps}"
    )
    cd = certified.diagnostics
    if "moment_residual" in cd:
        lines.append(
            f"  certified lower side: admissible wrenches ({cd['lower_evaluations']} "
            f"projections, {cd['projection_solver']}), equilibrium residual forces "
            f"{cd['force_residual']:.1e}, moments {cd['moment_residual']:.1e}"
        )
    elif cd.get("projection") == "not needed":
        lines.append(
            "  certified lower side: the polygon network's potentials alone (on course "
            "for the target: no projection)"
        )
    return lines


def _stiffness_text(k):
    """A contact stiffness of the table: the number, or ``mean (min to max)`` per contact."""
    if isinstance(k, float):
        return f"{k:g}"
    if k["min"] == k["max"]:
        return f"{k['mean']:g}"
    return f"{k['mean']:.6g} ({k['min']:.6g} to {k['max']:.6g})"


def _stiffness_line(result):
    kn, kt = result.kn, result.kt
    per_contact = not (isinstance(kn, float) and isinstance(kt, float))
    mean_kn = kn if isinstance(kn, float) else kn["mean"]
    mean_kt = kt if isinstance(kt, float) else kt["mean"]
    ratio = f"lambda {mean_kt / mean_kn:g}" + (" (of the means)" if per_contact else "")
    words = "   (mean (min to max) over the contacts)" if per_contact else ""
    return f"  kn {_stiffness_text(kn)}   kt {_stiffness_text(kt)}   {ratio}{words}"


def _units_lines(dim, thickness):
    """What the numbers are, and in 2D the file's out-of-plane thickness to divide by."""
    lines = list(UNITS_NOTE[dim])
    if dim == 2 and thickness is not None:
        lines += [
            f"  The file's cell is {thickness:.6g} thick in z (zhi - zlo): a 3D run of this slab",
            f"  reports these moduli divided by {thickness:.6g} (a LAMMPS 'dimension 2' run "
            "divides by the area, as here).",
        ]
    return lines


def _voigt_lines(result):
    """3D: the exact stiffness tensor in Voigt notation, its isotropic fit and anisotropy."""
    import numpy as np

    from ..core.tensors import isotropic_fit, universal_anisotropy, voigt

    C = voigt(result.stiffness_tensor)
    K, G, distance = isotropic_fit(result.stiffness_tensor, 3)
    names = ("11", "22", "33", "23", "13", "12")
    lines = [
        "",
        "  exact stiffness tensor, Voigt notation C_IJ (I, J = 11 22 33 23 13 12; engineering "
        "shear strains; 0: below 1e-12 of the largest):",
        f"  {'':<6}" + "".join(f"{n:>{COLUMN}}" for n in names),
    ]
    # entries at round-off of the largest (a lattice's symmetry zeros) print as 0
    tiny = 1e-12 * float(np.abs(C).max())

    def entry(v):
        return f" {'0':>{COLUMN - 1}}" if abs(v) <= tiny else f" {v:>{COLUMN - 1}.4e}"

    for i, n in enumerate(names):
        lines.append(f"  {n:<6}" + "".join(entry(v) for v in C[i]))
    m = result.moduli
    aniso = universal_anisotropy(K, G, m["K"].exact_stress or 0.0, m["G"].exact_stress or 0.0)
    index = "undefined (a mechanism)" if aniso is None else f"{aniso:.3g} (0 if isotropic)"
    lines.append(
        f"  isotropic fit K {K:.6g}, G {G:.6g} (= exact_strain); distance from it "
        f"|C - C_iso| / |C| {distance:.3g}; universal anisotropy index A^U {index}"
    )
    return lines


def _mechanism_line(d):
    """exact_stress 0: the zero-stiffness strains that make it so."""
    n = d.get("zero_stiffness_strains")
    if not n:
        return []
    return [
        f"  exact_stress 0: the network has {n} zero-stiffness strain(s), symmetric strains "
        "that cost no energy (a mechanism), so a stress with a part along one has infinite "
        "compliance"
    ]


def _header_lines(result, name, stiffness_from):
    """The assembly, its stiffness, cell, forces and removed particles (:func:`format_table`)."""
    d = result.diagnostics
    cells = (
        f"polygons {result.n_polygons}"
        if result.n_polygons is not None
        else f"dim {d.get('dim', 3)} (no polygons)"
    )
    lines = [
        f"assembly {display_path(name)}".rstrip(),
        f"  particles {result.n_particles}   contacts {result.n_contacts}   {cells}   Gamma "
        f"{result.coordination_number:.4f}   eta {result.solid_fraction:.4f}",
        _stiffness_line(result),
    ]
    if "cell" in d:
        vectors = ", ".join(
            f"{'abc'[k]} ({' '.join(f'{v:.6g}' for v in vec)})" for k, vec in enumerate(d["cell"])
        )
        lines.insert(2, f"  sheared cell: {vectors}")
    if stiffness_from and stiffness_from["kn"] == stiffness_from["kt"]:
        lines.append(f"  kn, kt from {stiffness_from['kn']}")
    elif stiffness_from:
        lines.append(f"  kn from {stiffness_from['kn']}; kt from {stiffness_from['kt']}")
    if "prestress" in d:
        lines.extend(_prestress_lines(d["prestress"]))
    if "effective_medium" in d:
        lines.extend(_medium_lines(d["effective_medium"]))
    rem = result.removed
    if rem.n_removed:
        lines.append(
            f"  removed: {len(rem.rattlers)} rattler(s), {len(rem.cluster_particles)} "
            f"particle(s) in {rem.n_clusters} detached cluster(s)"
        )
    if rem.spanning_clusters > 1:
        lines.append(
            f"  kept: {rem.spanning_clusters} interpenetrating networks, each spanning the "
            "cell, with no contact between them: the moduli are their sum"
        )
    return lines


def _solver_lines(d, chain):
    """Contact point, solvers and residuals, accuracy and notes (:func:`format_table`)."""
    lines = []
    rotating = "k_omega" in d
    if rotating:
        lines.append(
            f"  k_omega {float(d['k_omega']):g} (k_omega/(kn R_avg^2) = "
            f"{float(d['k_omega_scaled']):.4g}), "
            f"contact point {d['contact_point']} ({d['contact_point_formula']})"
        )
    prefix = "rotating " if rotating else ""
    pr = d.get("primal")
    if pr:
        lines.append(f"  {prefix}particle network: {pr['solver']}, residual {pr['residual']:.1e}")
    st = d.get("statics")
    if st and "moment_residual" in st:
        lines.append(
            f"  admissible wrenches (projection, {st['solver']}): equilibrium residual "
            f"forces {st['force_residual']:.1e}, moments {st['moment_residual']:.1e}"
        )
    elif st:
        lines.append(
            f"  equilibrated forces (projection, {st['solver']}): equilibrium residual "
            f"{st['equilibrium_residual']:.1e}"
        )
    if "dual" in d:
        du = d["dual"]
        identity = "P_sym" if rotating else "I"
        lines.append(
            f"  {prefix}polygon network:  {du['solver']}, residual {du['residual']:.1e}, "
            f"duality |C D - {identity}| {d['duality_error']:.1e}"
        )
    if "exact_stress_from" in d:
        lines.append(f"  exact_stress from the {d['exact_stress_from']}")
    lines.extend(_mechanism_line(d))
    if "dual_exact_failed" in d:
        lines.append(f"  note: {d['dual_exact_failed']}")
    if "accuracy" in d:
        lines.append(
            f"  exact moduli accurate to {d['accuracy']:.1e} (relative; energy against "
            f"stress{', and duality' if 'duality_error' in d else ''}), bound chain "
            f"checked to {chain['tolerance']:.1e}"
        )
    if "weak_springs" in d:
        lines.append(f"  note: {d['weak_springs']['note']}")
    if "k_omega_as_inf" in d:
        lines.append(f"  note: {d['k_omega_as_inf']['note']}")
    if "central_springs_at_kt_0" in d:
        c = d["central_springs_at_kt_0"]
        lines.append(_central_line(c["bond_style"], c))
    return lines


def format_table(result, name="", certified=None, stiffness_from=None, thickness=None):
    """A readable report of one :class:`~granbounds.analysis.moduli.Analysis`.

    With ``certified`` (a :class:`~granbounds.analysis.bounds.CertifiedBounds`) the neighbourhood
    and
    certified bounds follow the paper's six estimates; with ``stiffness_from`` (``{"kn":
    where, "kt": where}``) a line says where the stiffnesses came from; ``thickness`` (2D) is
    the out-of-plane thickness of the file's cell, printed with the units.
    """
    d = result.diagnostics
    lines = _header_lines(result, name, stiffness_from)
    lines.append("")
    values = [getattr(m, est) for m in result.moduli.values() for est in ESTIMATES]
    if certified is not None:
        values += [
            certified.moduli.get(k, {}).get(e) for k in result.moduli for e in CERTIFIED_ROWS
        ]
    fmt = number_format(values)
    lines.append(f"  {'estimate':<16}" + "".join(f"{k:>{COLUMN}}" for k in result.moduli))
    for est in ESTIMATES:
        row = f"  {est:<16}"
        for m in result.moduli.values():
            row += _cell(getattr(m, est), "refused", fmt)
        lines.append(row)
    if certified is not None:
        lines.extend(_certified_lines(result, certified, fmt))
    dim = 3 if result.n_polygons is None else d.get("dim", 2)
    if dim == 3:
        lines.extend(_voigt_lines(result))
    lines.append("")
    lines.extend(_units_lines(dim, thickness))
    lines.append("")
    chain = d["bound_chain"]
    lines.append(
        "  bound chain uniform_stress <= local_lower <= exact_stress <= exact_strain <= "
        f"local_upper <= uniform_strain: {'holds' if chain['holds'] else 'VIOLATED'}"
    )
    lines.extend(_solver_lines(d, chain))
    for est, why in result.refused.items():
        lines.append(f"  {est} refused: {why}")
    lines.append(f"  time {d['seconds']['total']:.2f} s")
    return "\n".join(lines)
