"""One module per command. Each builds a `run.Job` (setup / work(item) / merge) and runs it;
the CLI calls one function here per command."""
