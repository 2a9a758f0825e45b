"""The ground side: mission files, a MAVLink GCS client, and ``zagi-run`` (the whole stack)."""
