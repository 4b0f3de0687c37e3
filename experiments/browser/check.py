"""browser_check: open a trial's Meshcat page in a real browser and check what it draws.

Runs a short trial in which a mannequin stands within S of the robot (from the start, or, with
the laser tracker, from just after the background is recorded), so the robot stays stopped,
writes its recording.html, and opens it in headless Chromium. With --live it also serves the
same trial on a Meshcat server on localhost and opens that page mid-run: after --live-at
simulated seconds, while the simulation goes on at full speed, as ``ssm-trial --meshcat`` runs
it. --scenario and --set choose the trial (a laser-tracker scenario with three scanners, say);
--recording checks a recording made elsewhere, at its last frame or at --at.

What each element of the page draws is measured by taking it away: the page is screenshotted
as it is, then once with each element hidden (its node of Meshcat's scene tree made invisible
on the page), and the element's pixels are those that differ. Each screenshot must show:

* the robot (the plant's ``testbed_robot``);
* the SSM circles: the outer discs, in the colour of a command the scene shows (the hue of
  the discs' pixels over the floor; where no disc lies over the floor, as when the robot's
  small outer discs lie on its inner ones, the colour is not judged); the inner discs are
  counted and reported;
* the legs, at their size (a leg drawn as a 2 m cylinder covers far more than a leg's pixels);
* the legend (systems.display.view), in the page's upper left corner;
* each scanner of a laser-tracker scenario, where the scenario mounts it.

A page draws only what it has received: Chromium is driven by Playwright (a Debian Chromium
found on the PATH or in $CHROMIUM; no browser is downloaded), and each screenshot is taken once
the page has loaded, with the recording's animation paused at the frame checked, or, for the
live page, once it has received the server's whole scene (the live page draws the scene
progressively as the websocket messages arrive; a screenshot taken when the page's ``load``
event fires shows part of it). The live check also reads, with a websocket client of its own,
what the server sends a page connecting mid-run (``replay`` in the report: the legs with their
positions and scales, the red robot circles, the lit lamps, the legend).

Exit status 0 when every check passes, 1 when one fails, 2 when no Chromium is found (or on
bad usage). The screenshots and browser_check.json are written to ``--out``.
"""

import contextlib
import dataclasses as dc
import io
import json
import logging
import os
from pathlib import Path
import shutil
import threading
import time

import matplotlib.colors
import matplotlib.image
import numpy as np
from playwright.sync_api import Browser, Page, sync_playwright
from pydrake.common.yaml import yaml_load_data
from pydrake.geometry import Meshcat, MeshcatParams

from experiments import cli
from experiments.browser.meshcat_replay import replayed_scene, shown
from experiments.trial.command import run_trial
from hardware import command_line
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems.display.ssm import ROOT as SSM_ROOT
from systems.display.ssm import STATE_COLORS
from systems.display.tracking import ROOT as TRACKING_ROOT
from systems.display.view import LEGEND_PATH
from systems.world.people import PersonConfig

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars")
WINDOW = (1280, 800)
# A mannequin standing 1.85 m in front of the TCP, inside S = 2.15 m: the robot never leaves
# its start-up stop, so the page shows the same scene at any frame of the recording.
MANNEQUIN_AT = (0.0, 2.5)
# --nobody: nobody in the cell, and the robot held in its start-up stop (red circles) as in
# the standing-mannequin trial, so the two scenes differ only by the legs.
HELD_STOP_DWELL = 1000.0  # s: the resume dwell then
# Pixels an element must change to count as drawn. The inner discs are counted and reported,
# not required (an outer disc may cover them).
MIN_PIXELS = {"robot": 300, "circles": 300, "legs": 40, "legend": 20000, "scanner": 20}
MAX_LEG_PIXELS = 6000  # two 6 cm legs are a few hundred pixels; a 2 m cylinder is tens of k
CHANGED = 10.0 / 255.0  # a pixel differs when a channel moves by more than this
MIN_GREY_PIXELS = 30  # disc pixels over the floor needed to tell the discs' colour
# Deadlines (wall s) on a loaded machine; none of them is a measured figure.
READY_TIMEOUT = 180.0  # for the page to load / to receive the scene
SETTLE = 30.0  # for a received scene to be drawn (meshes load asynchronously)
# A failing page whose element pixels have not changed over this many checks in a row, and at
# least MIN_SETTLE s after the scene arrived, is drawn as it will stay: its check is final.
STABLE_CHECKS = 2
MIN_SETTLE = 8.0
LIVE_RUN = 300.0  # simulated s the live trial may run on while the page is checked
LOADED = "document.readyState === 'complete' && typeof viewer !== 'undefined'"
# Drake's page shows or hides its realtime-rate plot (#stats-plot) on the message the server
# sends right after the stored scene; the page handles messages in order, so once the plot's
# display is set, the page has handled the whole scene.
SCENE_RECEIVED = (
    "(() => { const p = document.getElementById('stats-plot'); "
    "return p !== null && p.style.display !== ''; })()"
)
NEXT_FRAME = "new Promise(r => requestAnimationFrame(() => r(true)))"
# Shows (visible = true) or hides the nodes of Meshcat's scene tree that match the patterns
# ('/'-separated names, '*' for any child); hidden nodes remember their visibility, which
# showing them restores. Returns the number of nodes matched.
SET_VISIBLE = """([patterns, visible]) => {
  let found = 0;
  const walk = (node, parts) => {
    if (parts.length === 0) {
      if (visible) {
        if ('checkVisible' in node) { node.object.visible = node.checkVisible; }
        delete node.checkVisible;
      } else {
        if (!('checkVisible' in node)) { node.checkVisible = node.object.visible; }
        node.object.visible = false;
      }
      found += 1;
      return;
    }
    const [head, ...rest] = parts;
    for (const name of (head === '*' ? Object.keys(node.children) : [head])) {
      if (node.children[name] !== undefined) { walk(node.children[name], rest); }
    }
  };
  for (const pattern of patterns) { walk(viewer.scene_tree, pattern.split('/')); }
  viewer.set_dirty();
  return found;
}"""
# The commands whose outer disc is shown: the discs' own visibility and their ancestors'.
COMMANDS_SHOWN = """(root) => {
  const shown = new Set();
  const ssm = viewer.scene_tree.children[root];
  if (ssm === undefined || !ssm.object.visible) { return []; }
  for (const group of ['robot', 'humans']) {
    const pool = ssm.children[group];
    if (pool === undefined || !pool.object.visible) { continue; }
    for (const circle of Object.values(pool.children)) {
      const discs = circle.object.visible && circle.children['outer'];
      if (!discs || !discs.object.visible || discs.children['disc'] === undefined) { continue; }
      for (const [name, disc] of Object.entries(discs.children['disc'].children)) {
        if (disc.object.visible) { shown.add(name); }
      }
    }
  }
  return [...shown];
}"""


# The scanners the page's scene has (systems.display.tracking draws one node per scanner).
SCANNERS_IN_SCENE = """(root) => {
  const tracking = viewer.scene_tree.children[root];
  const scanners = tracking && tracking.children['scanners'];
  return scanners ? Object.keys(scanners.children) : [];
}"""


def _node(path: str) -> str:
    return path.strip("/")


ELEMENTS = {
    "robot": ["drake/visualizer/testbed_robot"],
    "circles": [f"{_node(SSM_ROOT)}/{group}/*/outer" for group in ("robot", "humans")],
    "inner_circles": [f"{_node(SSM_ROOT)}/{group}/*/inner" for group in ("robot", "humans")],
    "legs": [f"{_node(SSM_ROOT)}/legs"],
    "legend": [_node(LEGEND_PATH)],
}
"""Element → the scene-tree nodes that draw it (scanners are added per scanner)."""


@dc.dataclass
class PageCheck:
    """What a page draws: pixels per element, the verdict, and what the page says."""

    screenshot: str
    pixels: dict
    failures: list
    notes: dict = dc.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failures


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


@contextlib.contextmanager
def chromium_page(chromium: str, url: str):
    """A headless Chromium (the binary at `chromium`, driven by Playwright) with one page of
    WINDOW's size that has started loading url."""
    with sync_playwright() as playwright:
        browser: Browser = playwright.chromium.launch(
            executable_path=chromium, args=list(CHROMIUM_ARGS), timeout=READY_TIMEOUT * 1000
        )
        try:
            page = browser.new_page(viewport={"width": WINDOW[0], "height": WINDOW[1]})
            page.set_default_timeout(READY_TIMEOUT * 1000)
            page.goto(url, wait_until="commit")
            yield page
        finally:
            browser.close()


def until(page: Page, expression: str, timeout: float = READY_TIMEOUT) -> bool:
    """Waits until a JavaScript expression is true on the page; False if not within timeout s."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.25)
    return True


def capture(page: Page) -> np.ndarray:
    """The page's pixels (rows, columns, RGB in [0, 1]) once one more frame is drawn."""
    page.evaluate(NEXT_FRAME)
    return np.asarray(matplotlib.image.imread(io.BytesIO(page.screenshot())), float)[..., :3]


def drawn_colour(with_it: np.ndarray, without: np.ndarray, mask: np.ndarray) -> str | None:
    """The command whose disc colour has the hue of the discs' pixels in mask where they lie
    over a grey (the floor; a disc over another disc, or over the robot, is another colour);
    None when too few of them do."""
    over_grey = mask & (matplotlib.colors.rgb_to_hsv(np.clip(without, 0.0, 1.0))[..., 1] < 0.12)
    if over_grey.sum() < MIN_GREY_PIXELS:
        return None
    hue = 2.0 * np.pi * matplotlib.colors.rgb_to_hsv(np.clip(with_it[over_grey], 0.0, 1.0))[:, 0]
    mean = np.angle(np.exp(1j * hue).mean())

    def distance(rgba) -> float:
        reference = 2.0 * np.pi * matplotlib.colors.rgb_to_hsv([rgba.r(), rgba.g(), rgba.b()])[0]
        return abs(np.angle(np.exp(1j * (mean - reference))))

    return min(STATE_COLORS, key=lambda c: distance(STATE_COLORS[c])).name.lower()


def check_page(page: Page, png: Path, *, scanners=()) -> PageCheck:
    """Screenshots the page into png, measures each element's pixels (see the module
    docstring) and checks them. scanners: the scanners the page must draw (besides those its
    scene has)."""
    elements = dict(ELEMENTS)
    in_scene = page.evaluate(SCANNERS_IN_SCENE, _node(TRACKING_ROOT))
    for name in sorted(set(scanners) | set(in_scene)):
        elements[f"scanner {name}"] = [f"{_node(TRACKING_ROOT)}/scanners/{name}"]
    full = capture(page)
    png.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(png, full)
    pixels, found, masks, without = {}, {}, {}, {}
    for name, patterns in elements.items():
        found[name] = page.evaluate(SET_VISIBLE, [patterns, False])
        without[name] = capture(page)
        page.evaluate(SET_VISIBLE, [patterns, True])
        masks[name] = np.abs(full - without[name]).max(axis=2) > CHANGED
        pixels[name] = int(masks[name].sum())
    shown_commands = sorted(page.evaluate(COMMANDS_SHOWN, _node(SSM_ROOT)))
    colour = drawn_colour(full, without["circles"], masks["circles"])
    failures = []
    for name, count in pixels.items():
        least = MIN_PIXELS.get(name.split()[0])
        if least is None:
            continue
        if not found[name]:
            failures.append(f"{name}: not in the page's scene")
        elif count < least:
            failures.append(f"{name}: {count} pixels, expected at least {least}")
    if pixels["legs"] > MAX_LEG_PIXELS:
        failures.append(
            f"legs: {pixels['legs']} pixels, more than two legs can cover "
            f"({MAX_LEG_PIXELS}): drawn at the wrong scale"
        )
    if colour is not None and colour not in shown_commands:
        failures.append(f"circles: drawn {colour}, the scene shows {shown_commands}")
    notes = {"commands_shown": shown_commands, "circles_colour": colour}
    return PageCheck(str(png), pixels, failures, notes)


def watch(page: Page, png: Path, *, scanners=(), settle: float = SETTLE) -> tuple[PageCheck, float]:
    """Checks the open page until the check passes, or `settle` s have passed, or the page has
    drawn the same pixels for STABLE_CHECKS checks in a row after MIN_SETTLE s (a scene that
    lacks an element then stays without it); the last check and the seconds it took."""
    start = time.monotonic()
    previous, stable = None, 0
    while True:
        check = check_page(page, png, scanners=scanners)
        waited = time.monotonic() - start
        stable = stable + 1 if check.pixels == previous else 1
        previous = check.pixels
        if check.ok or waited > settle or (stable >= STABLE_CHECKS and waited >= MIN_SETTLE):
            check.notes["stable_checks"] = stable
            return check, waited
        time.sleep(0.5)


def check_scenario(name: str, overrides: str | None = None, *, nobody: bool = False) -> Scenario:
    """The checked trial: the scenario with the check's people (the standing mannequin, or
    nobody with the robot held in its start-up stop), then `overrides` (whose ``people``, if
    given, replace the check's). With the laser tracker the mannequin enters once the
    background has been recorded."""
    scenario = cli.scenario_arg(name, overrides)
    given = yaml_load_data(overrides) if overrides else {}
    if "people" not in given:
        start = 0.0
        if isinstance(scenario.tracker, LaserTracker):
            start = round(scenario.tracker.background_recorded_at() + 0.05, 2)
        x, y = MANNEQUIN_AT
        mannequin = PersonConfig(
            id=1, start_time=start, waypoints=[[x, y], [x, y]], speeds=[0.5], dwells=[0.0]
        )
        scenario.people = [] if nobody else [mannequin]
    if nobody and "resume_dwell" not in given.get("ssm", {}):
        scenario.ssm = dc.replace(scenario.ssm, resume_dwell=HELD_STOP_DWELL)
    try:
        scenario.validate()
    except ValueError as error:
        raise command_line.UsageError(str(error)) from error
    return scenario


def scanner_names(scenario: Scenario) -> tuple[str, ...]:
    tracker = scenario.tracker
    return tuple(tracker.scanners) if isinstance(tracker, LaserTracker) else ()


@cli.releases_meshcat
def record(out: Path, scenario: Scenario, duration: float) -> Path:
    """Runs the trial with a recording; returns recording.html."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    run_trial(scenario, duration=duration, meshcat=meshcat, out_dir=out, quiet=True)
    return out / "recording.html"


def check_recording(
    chromium: str,
    recording: Path,
    png: Path,
    *,
    scanners=(),
    at: float | None = None,
    settle: float = SETTLE,
) -> PageCheck:
    """Opens recording.html (a file, no server), pauses its animation at `at` simulated
    seconds (None: its last frame) and checks what it draws."""
    with chromium_page(chromium, recording.resolve().as_uri()) as page:
        if not until(page, LOADED):
            return PageCheck(str(png), {}, [f"the page did not load in {READY_TIMEOUT:.0f} s"])
        duration = float(page.evaluate("viewer.animator.duration"))
        frame = duration if at is None else min(max(at, 0.0), duration)
        page.evaluate(f"viewer.animator.pause(); viewer.animator.seek({frame})")
        check, waited = watch(page, png, scanners=scanners, settle=settle)
    check.notes.update(recording_s=round(duration, 3), frame_s=round(frame, 3))
    check.notes["seconds_after_load"] = round(waited, 1)
    return check


def replay_summary(count: int, scene: dict[str, dict]) -> dict:
    """The SSM display's drawn objects in a replayed scene: the legs (translation and scale),
    the robot and human circles (slot -> the command colour their outer disc is drawn in),
    the lit lamps and whether the legend is there."""

    def drawn(group: str, suffix: str = "") -> list[str]:
        prefix = f"{SSM_ROOT}/{group}/"
        return sorted(
            p.removeprefix(SSM_ROOT + "/")
            for p in scene
            if p.startswith(prefix) and p.endswith(suffix) and shown(scene, p)
        )

    def circles(group: str) -> dict[str, str]:
        discs = [p for p in drawn(group) if "/outer/disc/" in p]
        return {p.split("/outer/")[0]: p.rsplit("/", 1)[1] for p in discs}

    legs = drawn("legs")
    return {
        "messages": count,
        "legs": {p: scene[f"{SSM_ROOT}/{p}"].get("translation") for p in legs},
        "leg_scales": {p: scene[f"{SSM_ROOT}/{p}"].get("scale") for p in legs},
        "robot_circles": circles("robot"),
        "human_circles": circles("humans"),
        "lamps": drawn("lamp"),
        "legend": shown(scene, LEGEND_PATH),
    }


@cli.releases_meshcat
def check_live(
    chromium: str,
    out: Path,
    scenario: Scenario,
    at: float,
    *,
    settle: float = SETTLE,
    run_for: float = LIVE_RUN,
) -> PageCheck:
    """Serves the trial live on localhost and opens its page after `at` simulated seconds (a
    page opened mid-run), while the simulation goes on at full speed (as ``ssm-trial
    --meshcat`` runs it) for at most `run_for` more simulated seconds.

    The page is checked once it has received the server's whole scene (Drake's page shows its
    realtime-rate plot on the message that follows the scene; the plot is then hidden, so
    that only the scene changes the screenshots), until every element is drawn, or `settle`
    s more. The notes say what the server sent a new connection at `at` (``replay``), the
    simulated time when the page was opened and when the last check was taken, and the wall
    seconds the page needed.
    """
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    ssm = make_ssm_diagram(scenario, meshcat)
    simulator = ssm.create_simulator(record=True)
    simulator.AdvanceTo(at)
    meshcat.Flush()  # every change so far has reached the server's scene
    url = meshcat.web_url()  # Meshcat's methods are for this thread only
    replay = replay_summary(*replayed_scene(url))
    png = out / "live_screenshot.png"
    outcome: dict = {}

    def browse() -> None:
        try:
            start = time.monotonic()
            with chromium_page(chromium, url) as page:
                if not until(page, SCENE_RECEIVED):
                    outcome["check"] = PageCheck(
                        str(png), {}, [f"the page got no scene in {READY_TIMEOUT:.0f} s"]
                    )
                    return
                outcome["ready_s"] = time.monotonic() - start
                page.evaluate("document.getElementById('stats-plot').style.visibility = 'hidden'")
                outcome["check"], _ = watch(
                    page, png, scanners=scanner_names(scenario), settle=settle
                )
                outcome["drawn_s"] = time.monotonic() - start
        except Exception as error:  # noqa: BLE001 (re-raised on the simulating thread)
            outcome["error"] = error

    thread = threading.Thread(target=browse, name="browser_check-live")
    thread.start()
    context = simulator.get_context()
    checked_at = None
    while thread.is_alive():
        if context.get_time() < at + run_for:
            simulator.AdvanceTo(context.get_time() + 0.1)
        else:
            thread.join(0.1)
        if checked_at is None and "drawn_s" in outcome:
            checked_at = context.get_time()
    thread.join()
    if "error" in outcome:
        raise outcome["error"]
    check = outcome["check"]
    check.notes.update(
        replay=replay,
        opened_at_sim_s=round(at, 2),
        checked_at_sim_s=None if checked_at is None else round(checked_at, 1),
        seconds_to_scene=round(outcome["ready_s"], 1) if "ready_s" in outcome else None,
        seconds_to_checked=round(outcome["drawn_s"], 1) if "drawn_s" in outcome else None,
    )
    return check


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(
        prog="python -m experiments.browser", description=__doc__.splitlines()[0]
    )
    cli.add_scenario_arguments(parser, "static_iso13855_oracle")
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
        help="check this recording.html instead of recording a new one (it must show the "
        "robot, circles, legs and the scenario's scanners at its last frame, or at --at)",
    )
    parser.add_argument(
        "--at",
        type=float,
        default=None,
        help="simulated seconds of the recording's frame to check (default: its last frame)",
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
        help="record the trial without the mannequin (a negative control: the legs "
        "check fails, and the check exits 1)",
    )
    return parser


def main(argv=None) -> int:
    return command_line.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    chromium = find_chromium()
    if chromium is None:
        raise command_line.UsageError(
            "no Chromium found (apt-get install chromium, or set $CHROMIUM)"
        )
    if args.recording is not None and not args.recording.is_file():
        raise command_line.UsageError(f"--recording: {args.recording} does not exist")
    logging.getLogger("drake").setLevel(logging.WARNING)
    scenario = check_scenario(args.scenario, args.overrides, nobody=args.nobody)
    args.out.mkdir(parents=True, exist_ok=True)
    recording = args.recording or record(args.out, scenario, args.duration)
    # A recording made elsewhere is checked for the scanners its own scene has.
    scanners = scanner_names(scenario) if args.recording is None else ()
    checks = {
        "recording": check_recording(
            chromium,
            recording,
            args.out / "screenshot.png",
            scanners=scanners,
            at=args.at,
        )
    }
    if args.live:
        checks["live"] = check_live(chromium, args.out, scenario, args.live_at)
    report = {name: dc.asdict(c) | {"ok": c.ok} for name, c in checks.items()}
    (args.out / "browser_check.json").write_text(json.dumps(report, indent=2) + "\n")
    for name, check in checks.items():
        print(f"{name}: {'ok' if check.ok else 'FAILED'} {check.pixels} -> {check.screenshot}")
        for failure in check.failures:
            print(f"  {failure}")
        if check.notes:
            print(f"  {json.dumps(check.notes)}")
    return command_line.EXIT_PASS if all(c.ok for c in checks.values()) else command_line.EXIT_FAIL
