"""The `nexus` binary, run as a subprocess."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any


class NexusError(RuntimeError):
    """A `nexus` command failed; the message is its `error: ...` line."""


def last_error_line(stderr: str) -> str:
    """The `error: ...` line of a failed command, or its last non-empty line."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for line in reversed(lines):
        if line.startswith("error:"):
            return line[len("error:") :].strip()
    return lines[-1] if lines else "no message"


def parse_json_stdout(stdout: str) -> Any:
    """The last JSON document a command printed (one per line)."""
    for line in reversed(stdout.splitlines()):
        line = line.strip()
        if line.startswith(("{", "[")):
            return json.loads(line)
    raise NexusError(f"no JSON on stdout: {stdout[-200:]!r}")


class Nexus:
    def __init__(self, binary: Path, timeout_s: float = 600.0):
        self.binary = Path(binary)
        self.timeout_s = timeout_s
        if not self.binary.is_file():
            raise FileNotFoundError(
                f"{self.binary} not found: build it with `cargo build --release -p nexus-cli` or pass --nexus"
            )

    def run(self, *args: str | Path, timeout_s: float | None = None) -> str:
        """Runs `nexus ARGS`; its stdout, or NexusError with its error line."""
        cmd = [str(self.binary), *map(str, args)]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s or self.timeout_s, check=False)
        except subprocess.TimeoutExpired as e:
            raise NexusError(f"`{' '.join(cmd[1:3])}` ran past {e.timeout:.0f} s") from e
        if done.returncode != 0:
            raise NexusError(last_error_line(done.stderr))
        return done.stdout

    def version(self) -> str:
        return self.run("--version").strip()

    def has_subcommand(self, name: str) -> bool:
        try:
            self.run(name, "--help", timeout_s=30)
        except NexusError:
            return False
        return True

    def sample(self, mesh: Path, out: Path, count: int, seed: int) -> None:
        self.run("sample", mesh, "--count", str(count), "--seed", str(seed), "-o", out)

    def generate(self, points: Path, out: Path, faces: int, seed: int, **options: Any) -> Any:
        """`nexus generate --json`: its report (counts, seconds per stage). `options`: `--name value` flags
        (`_` for `-`; None leaves a flag out)."""
        stdout = self.run("generate", points, "-o", out, "--faces", str(faces), "--seed", str(seed), "--json",
                          *_options(**options))
        return parse_json_stdout(stdout)

    def topology_generate(self, mesh: Path, out: Path, seed: int, **options: Any) -> Any:
        """`nexus topology generate --json`: faces for the mesh's own quantized vertices; `options` as `generate`'s."""
        stdout = self.run("topology", "generate", mesh, "-o", out, "--seed", str(seed), "--json",
                          *_options(**options))
        return parse_json_stdout(stdout)

    def eval_set(self, pred_dir: Path, gt_dir: Path, samples: int, seed: int) -> dict[str, dict[str, Any]]:
        """`nexus eval` in set mode: its per-mesh rows keyed by relative path."""
        stdout = self.run(
            "eval", pred_dir, gt_dir, "--samples", str(samples), "--seed", str(seed), "--json", timeout_s=24 * 3600
        )
        report = parse_json_stdout(stdout)
        return {row["path"]: row for row in report["meshes"]}


def _options(**given) -> list[str]:
    """`--name value` for each option given (not None), `_` in names as `-`."""
    return [x for k, v in given.items() if v is not None for x in (f"--{k.replace('_', '-')}", str(v))]
