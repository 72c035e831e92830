# flint sim audit logs=[<bag dir>,...] out=<report.json>
# Options, defaults and their docs: flint_sim.audit.AuditConfig (flint sim audit --help).
defaults:
  - /schema/command/sim_audit@_here_
  - _self_
