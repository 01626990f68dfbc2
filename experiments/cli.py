"""``rotsim`` command line: a thin layer over the functions a notebook calls, the top layer
(it imports rotsim, estimators and experiments; nothing imports it).

Usage::

    rotsim simulate SCENE --out DIR [--frames N] [--seed S] [--mode reference|calibrated] [--db]
                    [--no-bin] [--profiles]
    rotsim process CAPTURE.bin [CAPTURE_1.bin ...] --out map.nc [--frames N] [--mode ...]
                    [--layout 4lane|2lane] [--config FILE.toml] [--db] [--profiles]
    rotsim estimate MAP.nc|IMAGE --out detections.csv [--method M] [--background EMPTY.nc]
                    [--glint LATERAL DEPTH | --no-glint] [--leakage coherent|power] ...
    rotsim table3 --out DIR [--method M] [--input figure|map] [--cases a b ...] [--background]
                    [--glint LATERAL DEPTH | --no-glint] [--leakage coherent|power]
                    [--match measurable|nominal]
    rotsim sweep --grid sweep.toml --out DIR [--workers N | --scheduler ADDRESS] [--exact]

The methods ``M`` are :mod:`estimators.registry`'s. The fits' defaults are the best known
configuration: a glint prior of a person's size (``--glint 0.035 0.035``; ``--no-glint`` or
``--glint 0 0`` for none), the leakage's side lobe added coherently (``--leakage power``
departs) and, in ``table3``, estimates paired with each body's measurable position (``--match
nominal`` departs). The empty-site ``--background`` needs a second recording and stays opt-in.

Errors in the input are reported in one line naming the problem (exit status 2), never as a
traceback. A command imports only the modules it runs. JAX's persistent compilation cache
(``$ROTSIM_JAX_CACHE``, default ``~/.cache/rotsim/jax``) makes a second run skip compilation.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from estimators import registry
from rotsim import jaxcache


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


# rotsim.maps.PROCESSINGS and rotsim.presets.SITE_NAMES, written out so that the parser is
# built without importing JAX (tests/test_cli.py checks they agree)
PROCESSINGS = ("reference", "calibrated", "magnitude", "awr1843")
SITE_NAMES = ("awr1843-figure", "table1", "paper", "receiver")
SITE_HELP = (
    f"the site: {', '.join(SITE_NAMES)} (default paper for table2:<case> and table3, "
    "awr1843-figure for a scene file) or a site TOML file (rotsim calibrate writes one); a "
    "scene's own [site] table wins"
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rotsim", description=(__doc__ or "").split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="simulate a scene: capture, map, truth and figure")
    s.add_argument("scene", help="a scene TOML file or table2:<case> (a..n, aa..oo)")
    s.add_argument("--out", required=True, type=Path, help="output folder")
    s.add_argument("--frames", type=_positive, help="spread the FoV over N frames")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--mode", choices=PROCESSINGS, default="reference")
    s.add_argument("--site", help=SITE_HELP)
    s.add_argument("--db", action="store_true", help="store the map in dB")
    s.add_argument("--no-bin", action="store_true", help="do not write adc_data.bin")
    s.add_argument(
        "--profiles",
        action="store_true",
        help="map.nc also keeps each frame's complex range profile (--method focus, coherent)",
    )
    s.add_argument("--chunk", type=_positive, default=25, help="frames per chunk (memory)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")

    c = sub.add_parser("process", help="turn a DCA1000 capture into a range-angle map")
    c.add_argument("capture", nargs="+", type=Path, help="capture file(s), split parts in order")
    c.add_argument("--out", required=True, type=Path, help="output map.nc")
    c.add_argument("--frames", type=_positive, help="frames of the sweep (default: the file's)")
    c.add_argument("--mode", choices=PROCESSINGS, default="reference")
    c.add_argument(
        "--layout",
        choices=("4lane", "2lane"),
        default=None,
        help="word order without --setup (default 4lane); a set-up gives its own",
    )
    c.add_argument(
        "--setup",
        type=Path,
        help="mmWave Studio JSON export (*.mmwave.json): chirp, frame, channels and word format",
    )
    c.add_argument("--dca-config", type=Path, help="the DCA1000 cf.json, checked against --setup")
    c.add_argument(
        "--packets",
        action="store_true",
        help="the files keep DCA1000 packet headers: lost packets are zero-filled and reported, "
        "and the chirps they touch left out of the means",
    )
    c.add_argument(
        "--packet-bytes",
        type=_positive,
        default=None,
        help="data bytes per packet with --packets (default 1456, the DCA1000's)",
    )
    c.add_argument(
        "--config",
        type=Path,
        help="TOML with a [radar] table (or plain fields); with --setup, what it lacks (rotor)",
    )
    c.add_argument("--db", action="store_true", help="store the map in dB")
    c.add_argument(
        "--profiles",
        action="store_true",
        help="keep each frame's complex range profile in the map (--method focus, coherent)",
    )
    c.add_argument("--chunk", type=_positive, default=25, help="frames per chunk (memory)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    e = sub.add_parser("estimate", help="detect targets on a map.nc or a figure image")
    e.add_argument("input", type=Path, help="map.nc, or an image (PNG/JPEG) with the extents")
    e.add_argument(
        "--method",
        choices=registry.names(),
        default="morph",
        help="matched: the beam-matched filter (maps only); fit/posterior refine the "
        "detections: the physics model on maps, the local model (estimators.local_fit) on "
        "images; focus: the fit, its azimuths focused by the rotor arm's synthetic aperture "
        "(maps with complex profiles); coherent: the focus, plus the targets the profiles' "
        "phase detects that the map's magnitude misses",
    )
    e.add_argument("--out", required=True, type=Path, help="detections.csv (a PNG goes beside it)")
    e.add_argument(
        "--range-extent",
        nargs=2,
        type=float,
        metavar=("R0", "R1"),
        help="range at the left and right edges of the plot box (images)",
    )
    e.add_argument(
        "--angle-extent",
        nargs=2,
        type=float,
        metavar=("A0", "A1"),
        help="angle at the top and bottom edges of the plot box (images)",
    )
    e.add_argument("--known-count", type=_positive, help="morph: keep this many objects")
    e.add_argument(
        "--value-range",
        nargs=2,
        type=float,
        metavar=("V0", "V1"),
        help="colour bar's bottom and top values (dB) of an image: needed to fit it",
    )
    e.add_argument(
        "--corner",
        type=int,
        metavar="N",
        help="with --method posterior: a corner plot of detection N (0-based) beside the CSV",
    )
    e.add_argument(
        "--background",
        type=Path,
        metavar="EMPTY.nc",
        help="a map of the same site without targets, same sweep: CFAR and the matched filter "
        "subtract it, the fit and the posterior hold its static returns in their model",
    )
    _add_glint(e)
    _add_leakage(e)
    e.add_argument(
        "--pfa",
        type=float,
        help="coherent: the false alarm probability per map from noise (default 0.01)",
    )
    e.add_argument(
        "--merge-m",
        type=float,
        help="coherent: components closer than this (m) are one object (default 3, a car)",
    )

    t = sub.add_parser("table3", help="reproduce Table 3 from synthetic Table 2 scenes")
    t.add_argument("--out", required=True, type=Path, help="output folder")
    t.add_argument("--site", help=SITE_HELP)
    t.add_argument("--method", choices=registry.names(), default="morph")
    t.add_argument(
        "--input",
        choices=("figure", "map"),
        default=None,
        dest="source",
        help="renders (default for morph) or numeric maps (default, and required, otherwise)",
    )
    t.add_argument("--cases", nargs="+", help="Table 2 cases (default: all 29)")
    t.add_argument("--seed", type=int, default=0, help="the (first) seed (default 0)")
    t.add_argument(
        "--seeds",
        type=_positive,
        default=1,
        help="run N seeds from --seed in one command: each seed's table in DIR/seed<S>/, "
        "their mean and spread beside the paper's in DIR (default 1)",
    )
    t.add_argument("--frames", type=_positive, help="frames per sweep (default 800)")
    t.add_argument(
        "--text-car",
        action="store_true",
        help="add Section 3's car at 0 deg, 19 m to case a (not in Table 2)",
    )
    t.add_argument(
        "--workers",
        type=_positive,
        default=default_workers(),
        help="cases simulated in parallel processes (default: CPU cores, at most 8; "
        "the table does not depend on it)",
    )
    t.add_argument(
        "--background",
        action="store_true",
        help="also simulate each site without its targets (an empty-scene sweep): CFAR "
        "subtracts it, the fit and the posterior hold it in their model (not with morph)",
    )
    _add_glint(t)
    _add_leakage(t)
    t.add_argument(
        "--match",
        choices=("nominal", "measurable"),
        default="measurable",
        help="pair the estimates with each body's measurable range and azimuth (default: what "
        "the radar sees, a car's dominant face about 2 m before its centre) or with Table 2's "
        "positions (nominal, the paper's ground truth)",
    )
    t.add_argument(
        "--report",
        type=Path,
        metavar="DIR",
        help="also write the run's results page (commit, date, machine, command, tables, "
        "figures) into DIR and rebuild its index (the documentation's: docs/results)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    k = sub.add_parser(
        "calibrate",
        help="fit a site (floor, beam, range law) to a real map of known targets",
        description="Fit a site to a real map (map.nc or a figure) and the positions of known "
        "targets; write it as a site TOML for --site, with a JSON of every number and a plot.",
    )
    k.add_argument("real", type=Path, help="the real map: map.nc, or a figure (PNG/JPEG)")
    k.add_argument("--truth", required=True, type=Path, help="CSV of range_m, angle_deg")
    k.add_argument("--case", help="the truth CSV's case to use (its case column)")
    k.add_argument("--out", required=True, type=Path, help="the site TOML to write")
    k.add_argument(
        "--value-range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="a figure's colour bar: its bottom and top values (dB)",
    )
    k.add_argument("--base", help="the site the fit starts from (default awr1843-figure)")
    k.add_argument("--reference-range", type=float, help="R_ref of the range law (m)")
    k.add_argument("--boot", type=_positive, default=100, help="bootstrap draws of the beam")

    w = sub.add_parser(
        "sweep",
        help="a parameter sweep from a TOML grid (resumable; local or on Dask)",
        description="Simulate, estimate and score every point of a grid; a rerun computes only "
        "what is missing. The grid has a scene file's tables and keys (the documentation's "
        "File formats page).",
    )
    w.add_argument("--grid", required=True, type=Path, help="the grid (TOML)")
    w.add_argument("--out", required=True, type=Path, help="output folder (resumed if present)")
    w.add_argument("--site", help=SITE_HELP + "; the grid's own [site] keys win")
    where = w.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive,
        default=None,
        help="N > 1: a Dask LocalCluster of N worker processes (default: this process)",
    )
    where.add_argument("--scheduler", help="address of a running Dask scheduler")
    w.add_argument(
        "--exact", action="store_true", help="the full IF simulator instead of the map domain"
    )
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def default_workers() -> int:
    """One worker per CPU core, at most 8 (each holds about 1 GB while it simulates a sweep)."""
    return max(
        1,
        min(
            8,
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1),
        ),
    )


def _estimate(args: argparse.Namespace) -> int:
    from estimators.files import detect_file

    paths = detect_file(
        args.input,
        args.out,
        method=args.method,
        range_extent=args.range_extent,
        angle_extent=args.angle_extent,
        known_count=args.known_count,
        value_range=args.value_range,
        corner=args.corner,
        background=args.background,
        glint=_spread(args),
        leakage=args.leakage or "default",
        coherent_options={
            k: v for k, v in (("pfa", args.pfa), ("merge_m", args.merge_m)) if v is not None
        },
    )
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def _table3(args: argparse.Namespace) -> int:
    import time

    from experiments.table3 import run

    start = time.perf_counter()
    info = None
    if args.report is not None:  # the code that runs: its commit and tree state, taken now
        from experiments.report import run_info

        info = run_info(["rotsim", *args.argv], 0.0, ignore=[args.report])
    run(
        args.out,
        method=args.method,
        source=args.source,
        cases=args.cases,
        seed=args.seed,
        text_car=args.text_car,
        frames=args.frames,
        progress=not args.quiet,
        workers=args.workers,
        background=args.background,
        glint=_spread(args),
        leakage=args.leakage or "default",
        match=args.match,
        site=args.site,
        seeds=args.seeds,
    )
    if args.report is not None:
        from experiments.report import write_table3_report

        page = write_table3_report(
            args.out,
            args.report,
            command=["rotsim", *args.argv],
            wall_s=time.perf_counter() - start,
            cases=args.cases,
            info=info,
        )
        print(f"results page: {page}")
    return 0


def _add_glint(parser: argparse.ArgumentParser) -> None:
    glint = parser.add_mutually_exclusive_group()
    glint.add_argument(
        "--glint",
        nargs=2,
        type=float,
        metavar=("LATERAL", "DEPTH"),
        help="fit, posterior, focus, coherent: a prior on the bodies' size, their scatterers' "
        "RMS spread across and along the line of sight (m); the 90%% intervals then hold such "
        "bodies' glint (default 0.035 0.035, a person; 0 0: none, as --no-glint)",
    )
    glint.add_argument(
        "--no-glint",
        action="store_true",
        help="fit, posterior, focus, coherent: intervals of the noise alone, no glint prior",
    )


def _add_leakage(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--leakage",
        choices=("power", "coherent"),
        default=None,
        help="fit, posterior, focus, coherent: add each echo and the leakage's side lobe in "
        "amplitude at the phase that fits best (coherent, default) or in power",
    )


def _spread(args: argparse.Namespace):
    """The --glint prior: "default" when not given (the method's own, a person's), None for
    none (--no-glint or --glint 0 0), else a Spread."""
    if args.no_glint:
        return None
    if args.glint is None:
        return "default"
    if args.glint == [0.0, 0.0]:
        return None
    from rotsim.glint import Spread

    return Spread(*args.glint)


def _sweep(args: argparse.Namespace) -> int:
    from experiments import sweep

    try:
        info = sweep.run(
            args.grid,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            exact=args.exact,
            progress=not args.quiet,
            site=args.site,
        )
    except KeyboardInterrupt as exc:
        print(f"rotsim sweep: {exc or 'interrupted'}", file=sys.stderr)
        return 130
    print(sweep.format_info(info))
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from experiments.calibrate import run_command

    return run_command(args)


def _simulate(args: argparse.Namespace) -> int:
    import jax

    from rotsim import config as cfgmod
    from rotsim.pipeline import simulate_scene
    from rotsim.scene import load_scene
    from rotsim.site import load_site

    scene = load_scene(args.scene, site=load_site(args.site) if args.site else None)
    if args.frames:
        import dataclasses

        from rotsim.signal import with_config

        cfg = cfgmod.replace(scene.radar.config, frames=args.frames)
        scene = dataclasses.replace(scene, radar=with_config(scene.radar, cfg))
    paths = simulate_scene(
        scene,
        jax.random.key(args.seed),
        args.out,
        mode=args.mode,
        db=args.db,
        write_bin=not args.no_bin,
        chunk=args.chunk,
        progress=not args.quiet,
        profiles=args.profiles,
    )
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def _process(args: argparse.Namespace) -> int:
    from rotsim import config as cfgmod
    from rotsim.config import ConfigError
    from rotsim.dataset import save_map
    from rotsim.pipeline import process_capture

    cfg = cfgmod.RadarConfig()
    if args.config:
        cfg = cfgmod.load_config(args.config, base=cfg)
    paths = [str(p) for p in args.capture]
    if args.setup is not None:
        return _process_setup(args, cfg, paths)
    if args.dca_config is not None or args.packets or args.packet_bytes is not None:
        raise ConfigError(
            "--dca-config, --packets and --packet-bytes need --setup (the set-up file)"
        )
    if args.frames:
        cfg = cfgmod.replace(cfg, frames=args.frames)
    else:
        from rotsim.io.dca1000 import frame_nbytes

        size = sum(Path(p).stat().st_size for p in paths if Path(p).is_file())
        per = frame_nbytes(samples=cfg.samples, chirps=cfg.chirps, rx=cfg.rx)
        if size and size % per == 0:
            cfg = cfgmod.replace(cfg, frames=size // per)
    ds = process_capture(
        list(paths) if len(paths) > 1 else paths[0],
        cfg,
        layout=args.layout or "4lane",
        mode=args.mode,
        db=args.db,
        frames=args.frames,
        chunk=args.chunk,
        progress=not args.quiet,
        profiles=args.profiles,
    )
    save_map(ds, args.out)
    print(f"map: {args.out}")
    return 0


def _process_setup(args: argparse.Namespace, cfg, paths: list[str]) -> int:
    from rotsim.config import ConfigError
    from rotsim.dataset import save_map
    from rotsim.io.packets import PACKET_BYTES
    from rotsim.io.setup import read_setup
    from rotsim.pipeline import process_setup_capture

    if args.layout is not None:
        raise ConfigError("--layout and --setup: the set-up's laneEn gives the layout; drop one")
    if args.packet_bytes is not None and not args.packets:
        raise ConfigError("--packet-bytes without --packets: the capture has no packet headers")
    setup = read_setup(args.setup, dca_config=args.dca_config)
    ds = process_setup_capture(
        paths if len(paths) > 1 else paths[0],
        setup,
        cfg,
        mode=args.mode,
        db=args.db,
        frames=args.frames,
        chunk=args.chunk,
        progress=not args.quiet,
        packets=args.packets,
        packet_bytes=args.packet_bytes or PACKET_BYTES,
        profiles=args.profiles,
    )
    save_map(ds, args.out)
    packets = json.loads(ds.attrs["config"]).get("packets")
    if packets:
        print(f"packets: {packets}")
    print(f"map: {args.out}")
    return 0


# the commands that make or read maps and never use dask (the sweep's workers do)
WITHOUT_DASK = ("simulate", "process", "estimate")


def _keep_dask_out() -> None:
    """Keep dask from being imported by this process: xarray imports it, and writing a file
    dask.distributed, only to ask whether the arrays are dask's, and a map's never are. That is
    most of a second of the command's start-up (dask, distributed, tornado, scipy's fftpack).
    Only for a process that is the command (xarray caches the answer)."""
    if "dask" not in sys.modules:
        sys.modules["dask"] = None  # type: ignore[assignment]  # import dask: ImportError


def main(argv: list[str] | None = None) -> int:
    """Run the command line; ``argv`` defaults to the process's own (the ``rotsim`` command),
    and a call with it is taken to be the whole process (see ``_keep_dask_out``)."""
    args = _parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command as typed
    if argv is None and args.command in WITHOUT_DASK:
        _keep_dask_out()
    jaxcache.enable()
    try:
        commands = {
            "simulate": _simulate,
            "process": _process,
            "estimate": _estimate,
            "table3": _table3,
            "sweep": _sweep,
            "calibrate": _calibrate,
        }
        return commands[args.command](args)
    except (ValueError, OSError) as exc:
        # bad input or a failed read or write (missing file, no permission, disk full): one
        # line naming the problem, exit status 2, no traceback
        print(f"rotsim {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return 2


def error_line(exc: BaseException) -> str:
    """What the command line prints for an error: its message on one line. An ``OSError``
    raised by the operating system (disk full, no permission) is told by its reason and file."""
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror + (f": {exc.filename}" if exc.filename else "")
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
