"""The package as a user installs it: a wheel built from the source, installed into a fresh virtual
environment and run from a folder outside the checkout, finds its example graphs, demo photo and
proxies (package data), and renders.

The fresh environment reuses this one's installed dependencies (torch …) through a path file, so
nothing is downloaded; diffproxy itself comes only from the wheel.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHECKS = """
import json, sys
from pathlib import Path
import diffproxy
from diffproxy import cli, proxy
from diffproxy.commands.demo import DEMO_GRAPH, DEMO_PHOTO
from diffproxy.graph import load_graph
print(json.dumps({"file": diffproxy.__file__, "version": diffproxy.__version__,
                  "demo_photo": DEMO_PHOTO.is_file(), "demo_graph": load_graph(DEMO_GRAPH).name,
                  "proxy": proxy.load("brick").generator}))
sys.exit(cli.main(["graphs", "--json"]))
"""


def _run(args, cwd, env):
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_a_wheel_in_a_fresh_venv_works_outside_the_checkout(tmp_path):
    source = tmp_path / "source"                 # build from a copy: setuptools writes build/ beside the source
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "diffproxy", source / "diffproxy", ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
          "-w", str(wheels), str(source)], tmp_path, None)
    wheel = next(wheels.glob("diffproxy-*.whl"))

    env_dir = tmp_path / "fresh"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    fresh_python = env_dir / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(fresh_python), "install", "--no-deps", "--no-index", "-q",
          str(wheel)], tmp_path, None)
    purelib = Path(_run([str(fresh_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        tmp_path, None).strip())
    (purelib / "_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"OMP_NUM_THREADS": "1"}
    out = _run([str(fresh_python), "-c", CHECKS], work, env)
    first, _, listing = out.partition("\n")
    facts = json.loads(first)
    assert Path(facts["file"]).is_relative_to(env_dir) and facts["version"] == wheel.name.split("-")[1]
    assert facts["demo_photo"] and facts["demo_graph"] == "red brick wall" and facts["proxy"] == "brick"
    assert "red_brick" in json.loads(listing) and len(json.loads(listing)) >= 7
    _run([str(env_dir / "bin" / "diffproxy"), "render", "red_brick", "--res", "16", "--tile", "1", "-o", "out",
          "--quiet"], work, env)
    assert (work / "out" / "render.png").is_file() and (work / "out" / "material.mtlx").is_file()
