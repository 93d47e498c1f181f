"""Stage 6, the stages run end to end: pipeline, scenarios, Ray batches, tuning, recording."""

import os

# rerun reports a failed file write (disk full) in log lines of its own and then as an
# exception, which record.Recorder turns into one `error:` line: those crates' log lines
# are off unless RUST_LOG says otherwise (it is read when rerun is first imported)
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk=off")
