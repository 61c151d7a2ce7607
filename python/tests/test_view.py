"""The live view (`racer view`, `racer train --view`) in a real browser: Debian's headless
Chromium, driven by Selenium, against a tiny training in progress (issue 26, item 4).

One training goes through both ways of serving the page: first `racer train` with a
separate `racer view` (two browsers at once, the reward graph growing, the live picture
changing, the analysis page drawing), then the trainer is killed and the page must say so;
then `racer train --resume --view` finishes the stage and the page must say that it
finished and keep its data after the server is gone. The page publishes what it drew in
`window.racerView`, so the checks read the page's own state, not timings.

Set RACER_VIEW_SCREENSHOTS=DIR to keep full-page screenshots (docs/ has the README's)."""

import os
import pathlib
import re
import shutil
import signal
import subprocess
import textwrap
import time

import pytest

webdriver = pytest.importorskip("selenium.webdriver")
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

SHOTS = os.environ.get("RACER_VIEW_SCREENSHOTS")


def browser():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        pytest.fail("Chromium and ChromeDriver are needed: bash scripts/setup-browser.sh installs them")
    opts = Options()
    opts.binary_location = chromium
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1150"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(driver), options=opts)


def url_of(proc, pattern=r"(http://127\.0\.0\.1:\d+/)"):
    """The page address the process prints first."""
    deadline = time.time() + 60
    while time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        m = re.search(pattern, line)
        if m:
            return m.group(1)
    raise AssertionError(f"no view address printed (exit {proc.poll()})")


def state(d, key):
    return d.execute_script(f"return window.racerView.{key};")


T0 = time.time()


def wait(d, what, cond, timeout=120):
    print(f"{time.time() - T0:6.1f} s: waiting for {what}")
    try:
        return WebDriverWait(d, timeout, poll_frequency=0.2).until(lambda d: cond(d))
    except Exception as e:
        raise AssertionError(f"timed out waiting for {what}; banner: {d.find_element(By.ID, 'banner').text!r}") from e


def shot(d, name):
    if SHOTS:
        pathlib.Path(SHOTS).mkdir(parents=True, exist_ok=True)
        d.save_screenshot(os.path.join(SHOTS, name))


def test_the_live_view_in_a_real_browser(racer_bin, tmp_path):
    exp = tmp_path / "tiny.toml"
    exp.write_text(
        textwrap.dedent(
            """
            name = "tiny"
            seed = 3
            num_envs = 2
            threads = 1
            device = "cpu"
            iterations = 400
            eval_interval = 2
            eval_episodes = 2
            checkpoint_interval = 5
            env.sensor = ["STEREO_CAMERAS", "LIDAR"]
            env.camera.width = 48
            env.camera.height = 36
            ppo.rollout_steps = 256
            ppo.minibatch_size = 128
            ppo.epochs = 1
            """
        )
    )
    run = tmp_path / "tiny"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    trainer = subprocess.Popen([racer_bin, "train", str(exp), "--out", str(run)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # The stage directory appears with the trainer's first files.
    for _ in range(600):
        if (run / "config.toml").exists():
            break
        time.sleep(0.05)
    view = subprocess.Popen([racer_bin, "view", str(run), "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = second = None
    try:
        url = url_of(view)
        first, second = browser(), browser()
        for d in (first, second):
            d.get(url)
        wait(first, "3 points on the reward graph", lambda d: state(d, "graphPoints") >= 3)
        # Two browsers at once: both draw live frames of the same env.
        for d in (first, second):
            wait(d, "live frames", lambda d: state(d, "framesDrawn") >= 2)
        second.quit()
        second = None
        picture = first.find_element(By.ID, "topdown")
        before, n = picture.screenshot_as_png, state(first, "framesDrawn")
        wait(first, "a newer frame", lambda d: state(d, "framesDrawn") >= n + 3)
        after = picture.screenshot_as_png
        assert before != after, "the live picture did not change between frames"
        assert "training" in first.find_element(By.ID, "stats").text
        shot(first, "view_live.png")

        # The analysis page opens on the newest iteration whose trace holds an episode.
        first.find_element(By.ID, "tab-analysis").click()
        drawn = wait(first, "the default analysis", lambda d: state(d, "analysis"))
        assert drawn["episodes"] > 0, f"the default iteration holds no episode: {drawn}"
        chooser = Select(first.find_element(By.ID, "a-iter"))
        assert drawn["key"].endswith("/" + chooser.first_selected_option.get_attribute("value")), drawn
        assert drawn["segments"] > 0 and drawn["waypointBars"] > 0 and drawn["actionBars"] > 0, drawn
        rows = first.find_elements(By.CSS_SELECTOR, "#a-episodes tr")
        assert len(rows) == drawn["episodes"] + 1, "one table row per episode under the header"
        shot(first, "view_analysis.png")
        first.find_element(By.ID, "tab-live").click()

        # Killed mid-run: the page says the stage stopped and keeps its graph.
        points = state(first, "graphPoints")
        trainer.send_signal(signal.SIGKILL)
        trainer.wait()
        wait(first, "the stopped banner", lambda d: "stopped before it was done" in d.find_element(By.ID, "banner").text)
        assert state(first, "graphPoints") >= points
        view.terminate()
        view.wait()
        view = None

        # Resumed with --view to a few more iterations: the page says it finished, and keeps
        # its data once the server is gone.
        done_at = int((run / "progress.csv").read_text().strip().splitlines()[-1].split(",")[0]) + 4
        exp.write_text(exp.read_text().replace("iterations = 400", f"iterations = {done_at}"))
        trainer = subprocess.Popen(
            [racer_bin, "train", str(exp), "--out", str(run), "--resume", "--view", "--port", "0"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        first.get(url_of(trainer))
        wait(first, "the finished banner", lambda d: "finished" in d.find_element(By.ID, "banner").text)
        wait(first, f"all {done_at} iterations on the graph", lambda d: state(d, "graphPoints") == done_at, timeout=30)
        points = state(first, "graphPoints")
        assert trainer.wait(timeout=60) == 0
        wait(first, "the server-gone banner", lambda d: "not answering" in d.find_element(By.ID, "banner").text)
        assert state(first, "graphPoints") == points, "the page keeps the last data"
    finally:
        for d in (first, second):
            if d is not None:
                d.quit()
        for p in (trainer, view):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


def test_bad_run_directories_and_a_port_in_use_are_clear_errors(racer_bin, tmp_path):
    missing = subprocess.run([racer_bin, "view", str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    empty = subprocess.run([racer_bin, "view", str(tmp_path)], capture_output=True, text=True)
    assert empty.returncode == 2 and "holds no racer run" in empty.stderr
    (tmp_path / "progress.csv").write_text("time/iterations\n1\n")
    holder = subprocess.Popen([racer_bin, "view", str(tmp_path), "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = re.search(r":(\d+)/", url_of(holder)).group(1)
        busy = subprocess.run([racer_bin, "view", str(tmp_path), "--port", port], capture_output=True, text=True, timeout=30)
        assert busy.returncode == 2 and "in use" in busy.stderr and "--port" in busy.stderr, busy.stderr
        # --view checks the port before it trains anything.
        exp = tmp_path / "x.toml"
        exp.write_text('name = "x"\niterations = 1\n')
        train = subprocess.run([racer_bin, "train", str(exp), "--out", str(tmp_path / "x"), "--view", "--port", port], capture_output=True, text=True, timeout=60)
        assert train.returncode == 2 and "in use" in train.stderr
        assert not (tmp_path / "x" / "checkpoints").exists()
    finally:
        holder.kill()
        holder.wait()
