"""The runner behind `launch_fad.py`: start the node graph, watch it, stop it, summarise it.

    command_line   the options, the parameters they resolve to, the outputs checked first
    prediction     the stability verdicts printed before the run (fad_analysis.theory)
    processes      the nodes' commands and processes, their stop ladder, their memory and CPU
    supervisor     the run's end: completed, a node's fault or exit (and whom to blame)
    summary        the summary printed (or --json) and the --series export
    main           the whole run, in that order

Nothing here is imported by a node: the runner is the top layer (tests/test_layers.py).
"""
