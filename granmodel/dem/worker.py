"""One MPI rank of ``granmodel dem --mpi N``: ``mpiexec -n N python -m granmodel.dem.worker DIR/mpi_job.json``.

Every rank rebuilds the setup from the job file (problem and ``dem`` options as JSON), checks that its
fingerprint is the launcher's and runs it (:func:`granmodel.dem.runner.simulate_setup`).  A rank that fails
prints the error and leaves at once, without closing LAMMPS (the other ranks may be waiting in a
collective call), so that ``mpiexec`` ends the job.
"""
from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m granmodel.dem.worker DIR/mpi_job.json (started by 'granmodel dem --mpi N')",
              file=sys.stderr)
        return 2
    job_path = Path(argv[0])
    try:
        from granmodel import Problem
        from granmodel.dem.builder import build
        from granmodel.dem.runner import fingerprint, simulate_setup

        job = json.loads(job_path.read_text())
        setup = build(Problem.model_validate(job["problem"]), job["dem"])
        if fingerprint(setup) != job["fingerprint"]:
            raise RuntimeError("the rebuilt DEM input differs from the launcher's (fingerprint mismatch)")
        simulate_setup(setup, job_path.parent, progress=job["progress"], resume=job["resume"],
                  expected_ranks=job["ranks"])
    except BaseException as exc:  # noqa: BLE001 - every failure, Ctrl-C included, ends this rank now
        if not isinstance(exc, KeyboardInterrupt):
            traceback.print_exc()
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(130 if isinstance(exc, KeyboardInterrupt) else 1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
