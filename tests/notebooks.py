"""Execute a jupytext percent-format notebook of examples/ (shared by the notebook tests).

The file is converted in memory and executed with nbclient on the ``python3`` kernel; without
that kernel spec it runs as a script (``runpy``) in a subprocess with the same environment. The
working directory ``cwd`` is not examples/, so a notebook must find its scenes by itself.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest


def execute_notebook(notebook: Path, env: dict[str, str], cwd: Path, timeout: int = 900) -> str:
    """Run ``notebook`` with the extra environment ``env`` in ``cwd``; return the runner used."""
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        KernelSpecManager().get_kernel_spec("python3")
        have_kernel = True
    except NoSuchKernel:
        have_kernel = False
    if have_kernel:
        nb = jupytext.read(notebook)
        old = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=timeout,
                                             resources={"metadata": {"path": str(cwd)}})
            client.execute()
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        return "nbclient"
    code = f"import runpy; runpy.run_path({str(notebook)!r}, run_name='__main__')"
    subprocess.run([sys.executable, "-c", code], cwd=cwd, env={**os.environ, **env}, check=True, timeout=timeout)
    return "runpy"


def find_scene_cell(notebook: Path, name: str, script: bool) -> Path:
    """Execute only the notebook's (self-contained) ``find_scene`` cell and look ``name`` up, as
    a script (``__file__`` set to the notebook) or as under nbclient (no ``__file__``)."""
    cells = re.split(r"^# %%.*$", notebook.read_text(encoding="utf-8"), flags=re.M)
    (cell,) = [c for c in cells if "def find_scene(" in c]
    ns: dict = {"__name__": f"{notebook.stem}_lookup"}
    if script:
        ns["__file__"] = str(notebook)
    exec(compile(cell, str(notebook), "exec"), ns)
    return ns["find_scene"](name)
