"""Built-in commands, one module each: ``run``, ``plugins``, ``bench``.

Each module defines a :class:`~flint.core.command.Command` and registers it from its own
``register_commands`` hook (an entry point of the ``flint`` distribution). Later commands
(``label``, ``train``, ``eval``, ``check``, ``arena``) get a module here the same way. A command
wires plugins together with :mod:`flint.assemble`; it holds no method of its own.
"""
