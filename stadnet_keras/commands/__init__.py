"""The ``stadnet`` sub-commands: one thin module each, ``configure_parser(parser)`` and ``run(args) -> int``.

The table of :mod:`stadnet_keras.cli` names them; :mod:`stadnet_keras.commands.options` holds the
``--config`` / ``--set`` options the pipeline commands share.
"""
