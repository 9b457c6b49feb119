"""Plain functions behind the scripts: each takes a composed config and an output folder."""
