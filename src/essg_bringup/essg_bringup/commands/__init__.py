"""Subcommands of the `essg` command line (see essg_bringup.cli)."""
