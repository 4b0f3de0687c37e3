"""browser_check: open a trial's Meshcat page in a real browser and check what it draws.

Runs a short trial in which a mannequin stands within S of the robot from the start (so the
robot stays stopped and every frame shows the same scene), writes its recording.html, and opens
it in headless Chromium. With --live it also serves the same trial on a Meshcat server on
localhost, opens that page mid-run (after --live-at simulated seconds) and checks it too.
Each screenshot must show:

* the robot: orange pixels (the arm's colour);
* the SSM circles: the translucent red discs (stop) on the floor (the blue inner discs are
  counted and reported too);
* the legs: two brown leg cylinders, drawn below the robot (the mannequin stands in front of
  it, closer to the camera), at their size (a leg drawn as a 2 m cylinder fails the check:
  it covers far more than a leg's pixels).

Exit status 0 when every check passes, 1 when one fails, 2 when no Chromium is found (or on
bad usage). The screenshots are written next to the recording (``--out``).
"""

import dataclasses as dc
import json
import logging
import os
from pathlib import Path
import shutil
import subprocess
import tempfile

import matplotlib.colors
import matplotlib.image
import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from experiments import cli
from experiments.trial import run_trial
from ssm_diagram.builder import make_ssm_diagram

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
WINDOW = (1280, 800)
# A mannequin standing 1.85 m in front of the TCP from t = 0, inside S = 2.15 m: the robot never
# leaves its start-up stop, so the page shows the same scene at any frame of the recording.
STANDING_MANNEQUIN = (
    "{people: [{id: 1, kind: mannequin, start_time: 0.0, "
    "waypoints: [[0.0, 2.5], [0.0, 2.5]], speeds: [0.5], dwells: [0.0]}]}"
)
# Nobody in the cell, and the robot held in its start-up stop (red circles) as in the
# standing-mannequin trial, so the two scenes differ only by the legs.
NOBODY = "{people: [], ssm: {resume_dwell: 1000.0}}"
# The robot's blue inner discs are counted and reported but not required: Chromium takes the
# screenshot when the page has loaded, and where the recording's animation then is decides
# whether they have left their initial, invisible scale.
MIN_PIXELS = {"robot": 300, "circles": 300, "legs": 40}
MAX_LEG_PIXELS = 6000  # two 6 cm legs are a few hundred pixels; a 2 m cylinder is tens of k


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) binary, or None. $CHROMIUM overrides the search."""
    override = os.environ.get("CHROMIUM")
    if override:
        return override if Path(override).exists() else None
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(
    chromium: str, url: str, png: Path, *, wait_ms: int = 6000, timeout: float = 240.0
) -> Path:
    """A headless screenshot of url (software WebGL) into png, wait_ms after it started
    loading (a fixed wait: a live page never goes idle)."""
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    command = [
        chromium,
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--hide-scrollbars",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--timeout={wait_ms}",
        f"--screenshot={png}",
        url,
    ]
    # The browser's helper processes may keep inherited pipes open after it exits: its output
    # goes to a file, never to a pipe this process waits on.
    with tempfile.TemporaryFile("w+") as log:
        done = subprocess.run(
            command, stdout=log, stderr=log, stdin=subprocess.DEVNULL, timeout=timeout, check=False
        )
        log.seek(0)
        tail = log.read()[-300:]
    if not png.exists():
        raise RuntimeError(f"chromium wrote no screenshot (status {done.returncode}): {tail}")
    return png


@dc.dataclass
class PageCheck:
    """What a screenshot shows: pixel counts per object class, and the verdict."""

    screenshot: str
    pixels: dict
    failures: list

    @property
    def ok(self) -> bool:
        return not self.failures


def classify(png: Path) -> dict[str, np.ndarray]:
    """Boolean masks of the pixels of each drawn object class."""
    rgb = np.asarray(matplotlib.image.imread(png), float)[:, :, :3]
    hsv = matplotlib.colors.rgb_to_hsv(np.clip(rgb, 0.0, 1.0))
    hue, sat, val = hsv[..., 0] * 360.0, hsv[..., 1], hsv[..., 2]
    robot = (hue > 15) & (hue < 45) & (sat > 0.7) & (val > 0.6)
    brown = (hue > 5) & (hue < 40) & (sat > 0.3) & (sat < 0.8) & (val > 0.1) & (val < 0.5)
    legs = np.zeros_like(brown)
    rows = np.flatnonzero(robot.any(axis=1))
    if rows.size:
        # The legs stand in front of the robot and below its lowest point (the TCP at 1.2 m).
        legs[rows.max() + 1 :] = brown[rows.max() + 1 :]
    # A translucent red disc over the light floor is pink; the lamp's red sphere is saturated.
    circles = ((hue > 320) | (hue < 12)) & (sat > 0.15) & (sat < 0.75) & (val > 0.5)
    inner = (hue > 225) & (hue < 300) & (sat > 0.15) & (sat < 0.8) & (val > 0.45)
    return {"robot": robot, "legs": legs, "circles": circles, "inner_circles": inner}


def check_screenshot(png: Path, *, expect_legs: bool = True) -> PageCheck:
    """Checks that the robot, the circles and (expect_legs) the legs are drawn."""
    pixels = {name: int(mask.sum()) for name, mask in classify(png).items()}
    failures = [
        f"{name}: {pixels[name]} pixels, expected at least {least}"
        for name, least in MIN_PIXELS.items()
        if (expect_legs or name != "legs") and pixels[name] < least
    ]
    if pixels["legs"] > MAX_LEG_PIXELS:
        failures.append(
            f"legs: {pixels['legs']} pixels, more than two legs can cover "
            f"({MAX_LEG_PIXELS}): drawn at the wrong scale"
        )
    return PageCheck(str(png), pixels, failures)


def record(out: Path, overrides: str, duration: float) -> Path:
    """Runs the standing-mannequin trial with a recording; returns recording.html."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = cli.scenario_arg("static_iso13855_oracle", overrides)
    run_trial(scenario, duration=duration, meshcat=meshcat, out_dir=out)
    return out / "recording.html"


def check_live(
    chromium: str, out: Path, overrides: str, at: float, *, record: bool = True
) -> PageCheck:
    """Serves the trial live on localhost, opens the page after `at` simulated seconds (a page
    opened mid-run) and checks it."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = cli.scenario_arg("static_iso13855_oracle", overrides)
    ssm = make_ssm_diagram(scenario, meshcat)
    simulator = ssm.create_simulator(record=record)
    simulator.AdvanceTo(at)
    meshcat.Flush()  # every change so far has reached the server's scene
    png = screenshot(chromium, meshcat.web_url(), out / "live_screenshot.png")
    simulator.AdvanceTo(at + 0.5)  # the run goes on after the page was opened
    return check_screenshot(png)


def build_parser() -> cli.Parser:
    parser = cli.Parser(prog="browser_check", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/browser_check"),
        help="directory for recording.html and the screenshots",
    )
    parser.add_argument(
        "--recording",
        type=Path,
        default=None,
        help="check this recording.html instead of recording a new one "
        "(it must show the robot, circles and legs at the end)",
    )
    parser.add_argument(
        "--duration", type=float, default=1.0, help="simulated seconds of the recorded trial"
    )
    parser.add_argument(
        "--live", action="store_true", help="also check a live Meshcat page opened mid-run"
    )
    parser.add_argument(
        "--live-at",
        type=float,
        default=1.0,
        help="simulated seconds before the live page is opened",
    )
    parser.add_argument(
        "--nobody",
        action="store_true",
        help="record the trial without the mannequin (a negative control: the "
        "legs check must fail)",
    )
    return parser


def main(argv=None) -> int:
    return cli.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    chromium = find_chromium()
    if chromium is None:
        raise cli.UsageError("no Chromium found (apt-get install chromium, or set $CHROMIUM)")
    if args.recording is not None and not args.recording.is_file():
        raise cli.UsageError(f"--recording: {args.recording} does not exist")
    logging.getLogger("drake").setLevel(logging.WARNING)
    overrides = NOBODY if args.nobody else STANDING_MANNEQUIN
    args.out.mkdir(parents=True, exist_ok=True)
    recording = args.recording or record(args.out, overrides, args.duration)
    png = screenshot(chromium, recording.resolve().as_uri(), args.out / "screenshot.png")
    checks = {"recording": check_screenshot(png, expect_legs=not args.nobody)}
    if args.live:
        checks["live"] = check_live(chromium, args.out, overrides, args.live_at)
    report = {name: dc.asdict(c) | {"ok": c.ok} for name, c in checks.items()}
    (args.out / "browser_check.json").write_text(json.dumps(report, indent=2) + "\n")
    for name, check in checks.items():
        print(f"{name}: {'ok' if check.ok else 'FAILED'} {check.pixels} -> {check.screenshot}")
        for failure in check.failures:
            print(f"  {failure}")
    return cli.EXIT_PASS if all(c.ok for c in checks.values()) else cli.EXIT_FAIL


if __name__ == "__main__":
    raise SystemExit(main())
