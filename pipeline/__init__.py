"""The top floor: command line, orchestration, batch and plugins. No stage imports it."""
