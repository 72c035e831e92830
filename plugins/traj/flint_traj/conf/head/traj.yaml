# @package head.traj
# The MLP head trained with traj labels. Default location: $FLINT_HEADS/traj.safetensors (FLINT_HEADS
# defaults to ./heads); override with head.traj.checkpoint=PATH.
name: mlp
checkpoint: ${oc.env:FLINT_HEADS,heads}/traj.safetensors
