"""Mass matching: ``nrp batch`` (manifest or folder of scans, local workers or Dask, resumable).

See :mod:`nrp_core.batch.runner` for the flow, :mod:`nrp_core.batch.store` for the output
folder, :mod:`nrp_core.batch.manifest` for the input formats.
"""

from nrp_core.batch.manifest import Job, assign_keys, folder_jobs, read_manifest
from nrp_core.batch.runner import format_report, run_batch
from nrp_core.batch.store import OutputDir, read_summary

__all__ = [
    "Job",
    "read_manifest",
    "folder_jobs",
    "assign_keys",
    "run_batch",
    "format_report",
    "OutputDir",
    "read_summary",
]
