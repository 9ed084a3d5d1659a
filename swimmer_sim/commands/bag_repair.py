"""``swimmer-sim bag-repair BAG``: make a bag whose recorder was killed complete again.

Rewrites each ``.mcap`` that lacks its summary from the records that are intact (every chunk
flushed before the kill), with chunk indexes and statistics, keeps the original as
``<file>.truncated`` (unless ``--no-backup``), and writes ``metadata.yaml``. A complete bag is
left as it is, apart from metadata.yaml being rewritten from the file. See
:mod:`swimmer_sim.recording.repair`.
"""

from __future__ import annotations

from pathlib import Path

from ..recording.repair import repair_bag
from .bag_info import format_size

NAME = "bag-repair"
HELP = "rebuild the summary and metadata.yaml of a bag whose recorder was killed"


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    parser.add_argument("--no-backup", action="store_true",
                        help="do not keep the truncated original as <file>.truncated")


def run(args) -> int:
    path = Path(args.bag)
    if not path.exists():
        raise ValueError(f"argument BAG: no such file or directory: {path}")
    try:
        report = repair_bag(path, backup=not args.no_backup)
    except (FileNotFoundError, OSError) as exc:
        raise ValueError(f"argument BAG: {exc}") from None
    for f in report.files:
        if f.was_complete:
            print(f"{f.path.name}: complete, {f.messages} messages, left unchanged")
        else:
            backup = f", original kept as {f.backup.name}" if f.backup else ""
            print(f"{f.path.name}: repaired, {f.messages} messages salvaged from "
                  f"{format_size(f.salvaged_bytes)}; {format_size(f.lost_bytes)} at the end "
                  f"unreadable ({f.error or 'truncated'}){backup}")
    if report.metadata_written:
        print(f"wrote {report.bag / 'metadata.yaml'}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
