"""The `csom` command's subcommands: offline tools that call the cores without DDS."""
