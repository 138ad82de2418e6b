"""The one resume protocol of the scenes: a checkpoint and one state file.

A resumable run (the compression protocol, a shear run, a scene file) keeps two files: the
simulation's checkpoint (:meth:`mcdem.Simulation.save`, contact history included) and a JSON
state file written atomically right after it, which holds

* ``inputs_digest``: the digest of everything that defines the run (the piston plan, the
  shear parameters, the scene's physics); a saved run of other inputs is never continued,
* ``step``: the checkpoint's step (the two files are written in that order, so a crash
  between them leaves a state file one checkpoint behind, which :meth:`ResumableRun.load`
  reports instead of continuing from the wrong pair; ``None`` in files of an older format
  that did not record it),
* whatever the run needs to continue: its samples so far, the trajectory writer's position.

A run calls :meth:`ResumableRun.load` once (``None``: start afresh) and
:meth:`ResumableRun.save` at every checkpoint. Every refusal is an
:class:`~mcdem.InputError` that names the file and ends with the way out (``fresh_hint``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..engine import Simulation
from ..errors import InputError
from ..io.files import stable_hash, to_jsonable, write_json

__all__ = ["ResumableRun"]


class ResumableRun:
    """The checkpoint and state file of one run.

    Args:
        checkpoint: the checkpoint file.
        state_file: the JSON state file beside it.
        inputs: what defines the run (JSON-able); its digest is stored and compared.
        mismatch: the refusal of a saved run of other inputs, formatted with ``dir`` (the
            state file's folder), ``checkpoint``, ``saved`` and ``requested`` (the inputs).
        fresh_hint: how to start afresh, appended to every refusal (``""``: nothing, the
            caller adds its own).
        prefix: put before every refusal (``"resume: "``).
        legacy: reads a state file of an older format (no ``inputs_digest``): returns it as
            the current format (``step`` and the run's fields) if it belongs to this run,
            else ``None`` (then refused as a mismatch).
    """

    def __init__(
        self,
        checkpoint: str | Path,
        state_file: str | Path,
        inputs,
        mismatch: str,
        fresh_hint: str = "",
        prefix: str = "",
        legacy=None,
    ):
        self.checkpoint = Path(checkpoint)
        self.state_file = Path(state_file)
        self.inputs = to_jsonable(inputs)
        self.digest = stable_hash(self.inputs)
        self.mismatch = mismatch
        self.fresh_hint = fresh_hint
        self.prefix = prefix
        self.legacy = legacy

    def _refuse(self, message: str):
        message = self.prefix + message
        raise InputError(f"{message}; {self.fresh_hint}" if self.fresh_hint else message)

    def _mismatch(self, saved) -> str:
        return self.mismatch.format(
            dir=self.state_file.parent,
            checkpoint=self.checkpoint,
            saved=saved,
            requested=self.inputs,
        )

    def saved(self, need_checkpoint: bool = True) -> dict | None:
        """The saved state of this run, or ``None`` when there is none (no state file).
        Refuses a state of other inputs, an unreadable one, or (``need_checkpoint``) one
        without its checkpoint."""
        if not self.state_file.is_file():
            return None
        try:
            state = json.loads(self.state_file.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            self._refuse(f"{self.state_file}: unreadable ({exc})")
        if "inputs_digest" not in state and self.legacy is not None:
            old = state
            state = self.legacy(old)
            if state is None:
                self._refuse(self._mismatch(old))
            state = {**state, "inputs_digest": self.digest, "inputs": self.inputs}
        if state.get("inputs_digest") != self.digest:
            self._refuse(self._mismatch(state.get("inputs")))
        if need_checkpoint and not self.checkpoint.is_file():
            self._refuse(f"{self.state_file}: its checkpoint {self.checkpoint.name} is missing")
        return state

    def load(self, state: dict | None = None) -> tuple[Simulation, dict] | None:
        """``(simulation at the checkpoint, saved state)`` to continue, or ``None`` to start
        afresh; refuses (see :meth:`saved`) and refuses a checkpoint and state file out of
        step (a save that was interrupted between the two). ``state``: what :meth:`saved`
        already returned (the state file is then not read again)."""
        if state is None:
            state = self.saved()
        if state is None:
            return None
        if not self.checkpoint.is_file():
            self._refuse(f"{self.state_file}: its checkpoint {self.checkpoint.name} is missing")
        sim = Simulation.load(self.checkpoint)
        if state.get("step") is not None and sim.step != state["step"]:
            self._refuse(
                f"{self.checkpoint} (step {sim.step}) and {self.state_file.name} (step "
                f"{state['step']}) are out of step (a save was interrupted)"
            )
        return sim, state

    def save(self, sim: Simulation, state: dict) -> None:
        """The checkpoint, then the state file (both atomic)."""
        sim.save(self.checkpoint)
        self.write_state(sim.step, state)

    def write_state(self, step: int, state: dict) -> None:
        """The state file alone, for the checkpoint already on disk at ``step`` (a run that
        ends without a new checkpoint: a failed run keeps its last good one)."""
        write_json(
            self.state_file,
            {"inputs_digest": self.digest, "inputs": self.inputs, "step": step, **state},
            indent=None,
        )

    def clear(self) -> None:
        """Remove both files (a fresh start)."""
        self.checkpoint.unlink(missing_ok=True)
        self.state_file.unlink(missing_ok=True)
