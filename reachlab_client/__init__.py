"""reachlab_client: a client of the reachlab service (``reachlab remote ...``), on httpx.

Apart from the science library so that ``import reachlab`` needs no HTTP package: ``client``
talks to the service, ``folders`` plans a folder's upload.  Install with
``pip install reachlab[client]``.
"""

from reachlab_client.client import DEFAULT_URL, Remote, RemoteError, names_to_ids, progress_bar
from reachlab_client.folders import FolderPlan, folder_plan, subjects_csv_record, validate_plan

__all__ = [
    "DEFAULT_URL",
    "FolderPlan",
    "Remote",
    "RemoteError",
    "folder_plan",
    "names_to_ids",
    "progress_bar",
    "subjects_csv_record",
    "validate_plan",
]
