"""The measurement tools' shared options and their checks, in one home (a private module:
not a tool, it has no `main`).

Every tool that times solvers on a droplet's own Poisson systems
(`preconditioner_scaling.droplet_systems`) takes the same five options, --l0, --systems,
--repeats, --warmup and --gap; each tool gives its defaults. A count below 1 or an l0 that is
not positive stops the tool before any work with argparse's one-line error (exit 2).
"""

SYSTEM_COUNTS = ("systems", "repeats", "warmup", "gap")


def add_system_arguments(ap, *, l0, systems, repeats, warmup, gap, repeats_help):
    """--l0 (one spacing if `l0` is a number, several if a tuple), --systems, --repeats,
    --warmup, --gap on the ArgumentParser `ap`, with these defaults."""
    if isinstance(l0, tuple):
        ap.add_argument("--l0", type=float, nargs="+", default=list(l0),
                        help="particle spacings of the droplets, mm (0.2: 452 particles, "
                             "0.0425: about 10^4)")
    else:
        ap.add_argument("--l0", type=float, default=l0, help="particle spacing of the droplet, mm")
    ap.add_argument("--systems", type=int, default=systems, help="Poisson systems taken per l0 (>= 1)")
    ap.add_argument("--repeats", type=int, default=repeats, help=f"{repeats_help} (>= 1)")
    ap.add_argument("--warmup", type=int, default=warmup, help="steps before the first system (>= 1)")
    ap.add_argument("--gap", type=int, default=gap, help="steps between systems (>= 1)")


def check_counts(ap, args, names):
    """ap.error for the first option of `names` below 1."""
    for name in names:
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")


def check_l0(ap, args):
    """ap.error unless every --l0 is > 0 mm."""
    values = args.l0 if isinstance(args.l0, list) else [args.l0]
    if not all(v > 0 for v in values):
        ap.error(f"--l0 must be > 0 mm, got {args.l0}")


def check_system_arguments(ap, args):
    """The checks of add_system_arguments' options."""
    check_counts(ap, args, SYSTEM_COUNTS)
    check_l0(ap, args)
