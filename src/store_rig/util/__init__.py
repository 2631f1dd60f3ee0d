"""Small helpers with no knowledge of the rig: CDR writing, YAML parsing, HTML reports."""
