"""``python -m rcm_edu COMMAND``: the package's command line.

Commands:
    student [OUT] [--force]   write the student version of the notebooks (answers removed) to OUT
                              (default: student/); notebooks already there are kept unless --force
    nbgrader-source COURSE [--notebooks DIR]
                              write the nbgrader source of each graded notebook (answers, autograder cells, hidden
                              tests) to COURSE/source/<notebook>/, and grading/nbgrader_config.py to COURSE if it has
                              none: then `nbgrader generate_assignment <notebook>` in COURSE (``make release``)
    demo [--out PNG] [--seed N] [--resolution WxH]
                              click each target's centre pixel headless (no browser, no 3-D view); print a table
                              (pixel, world point, tip error in mm) and write the camera view with the clicks marked
    app [--port P] [--max-kernels K] [--idle-timeout S]
                              serve the click app on 127.0.0.1 with a token (``make app``; see rcm_edu.serve);
                              --port 0 picks a free port
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

#: The course's checkout: its notebooks/ and grading/ (the nbgrader configuration).
REPO = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the command; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m rcm_edu", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    student = commands.add_parser("student", help="write the student version of the notebooks")
    student.add_argument("out", nargs="?", default="student", type=Path)
    student.add_argument("--notebooks", default=REPO / "notebooks", type=Path)
    student.add_argument("--force", action="store_true", help="replace notebooks already in OUT")
    source = commands.add_parser("nbgrader-source", help="write the nbgrader source of the graded notebooks")
    source.add_argument("course", type=Path, help="the nbgrader course directory")
    source.add_argument("--notebooks", default=REPO / "notebooks", type=Path)
    demo = commands.add_parser("demo", help="click each target headless; print a table and write a PNG")
    demo.add_argument("--out", default=Path("click_demo.png"), type=Path, help="the PNG to write")
    demo.add_argument("--seed", default=0, type=int, help="the scene's seed")
    demo.add_argument("--resolution", default="1280x720", help="camera size, WIDTHxHEIGHT pixels")
    app = commands.add_parser("app", help="serve the click app on 127.0.0.1 with a token (Voila in a Jupyter server)")
    # Defaults: those of rcm_edu.serve.serve_app (8866, 6 kernels, 600 s, 60 s), not imported here (jupyter_server).
    app.add_argument("--port", type=int, help="the port on 127.0.0.1, 1024 to 65535 (0: any free one); never moved")
    app.add_argument("--max-kernels", type=int, help="how many pages may run at once")
    app.add_argument("--idle-timeout", type=int, help="s idle before a kernel no page uses is shut down")
    app.add_argument("--cull-interval", type=int, help="how often (s) idle kernels are looked for")
    args = parser.parse_args(argv)
    if args.command == "student":
        from .course import write_student_version

        if not any(args.notebooks.glob("*.ipynb")):
            print(f"no notebooks in {args.notebooks}: run from a clone of the course, or pass --notebooks DIR")
            return 2
        for path, written in write_student_version(args.notebooks, args.out, overwrite=args.force).items():
            print(f"wrote {path}" if written else f"kept {path} (your own work; --force replaces it)")
    elif args.command == "nbgrader-source":
        return write_course_source(args.course, args.notebooks)
    elif args.command == "demo":
        return run_demo(args.out, args.seed, args.resolution)
    elif args.command == "app":
        from .serve import serve_app

        given = {"port": args.port, "max_kernels": args.max_kernels, "idle_timeout": args.idle_timeout,
                 "cull_interval": args.cull_interval}
        return serve_app(**{name: value for name, value in given.items() if value is not None})
    return 0


def write_course_source(course: Path, notebooks: Path) -> int:
    """Write the nbgrader source of ``notebooks`` into ``course`` (and its config if missing); print what was written.

    Returns 2 when a notebook's points disagree, no notebook has a graded exercise (no ``points-N`` cell) or the
    course has no config and this is no clone of the course (no grading/nbgrader_config.py to copy), else 0.
    """
    from .course import write_nbgrader_source

    config, template = course / "nbgrader_config.py", REPO / "grading" / "nbgrader_config.py"
    if not config.exists() and not template.exists():
        print(f"no {config} and no {template} to copy: run from a clone of the course, or write the config")
        return 2
    course.mkdir(parents=True, exist_ok=True)
    if not config.exists():
        shutil.copy(template, config)
        print(f"wrote {config}")
    try:
        written = write_nbgrader_source(notebooks, course)
    except ValueError as exc:  # rcm_edu.errors.InputError: a notebook the converter cannot grade, and why
        print(exc)
        return 2
    if not written:
        print(f"no graded notebook in {notebooks}: an exercise's check cell carries the tag points-N")
        return 2
    for assignment, path in written.items():
        print(f"wrote {path} (assignment {assignment})")
    return 0


def run_demo(out: Path, seed: int = 0, resolution: str = "1280x720") -> int:
    """Click each target's centre pixel from the home pose; print the table, write the PNG; 0 if all reached."""
    import math

    from PIL import Image, ImageDraw

    from .params import CameraSpec
    from .pictures import mark_pixel
    from .pipeline import ClickSession, centre_pixel
    from .sim import RCMSim

    try:
        width, height = (int(n) for n in resolution.lower().split("x"))
        camera = CameraSpec(width, height)
    except ValueError as exc:
        print(f"--resolution must be WIDTHxHEIGHT in pixels, e.g. 1280x720 ({exc})")
        return 2
    with RCMSim(camera=camera, seed=seed) as sim:  # the click pipeline without widgets
        sim.set_robot_collisions(False)
        session = ClickSession(sim, speed=math.inf)
        picture = sim.render().rgb
        print(f"{'target':15s} {'pixel (u, v)':>16s} {'world point (mm)':>28s} {'tip error (mm)':>15s}  result")
        failures = 0
        labels = []
        for body, target in zip(sim.target_ids, sim.scene.targets, strict=True):
            session.home()
            session.frame = sim.render()
            u, v = centre_pixel(session.frame, body)
            result = session.click(u, v)
            failures += not result.ok
            point = "" if result.p_world is None else ", ".join(f"{1e3 * x:7.2f}" for x in result.p_world)
            error = "" if result.error is None else f"{1e3 * result.error:.3f}"
            print(f"{target.name:15s} {f'({u:.0f}, {v:.0f})':>16s} {point:>28s} {error:>15s}  "
                  f"{'ok' if result.ok else result.message}")
            picture = mark_pixel(picture, u, v)
            labels.append((u, v, f"{target.name}: {error} mm"))
        image = Image.fromarray(picture)
        draw = ImageDraw.Draw(image)
        for u, v, text in labels:
            draw.text((u + 14, v - 18), text, fill=(0, 0, 0))
        image.save(out)
    print(f"wrote {out} (the home view, {width}x{height}, the clicks marked)")
    return 1 if failures else 0
