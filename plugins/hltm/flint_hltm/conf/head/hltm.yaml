# @package head.hltm
# The MLP head trained with hltm labels. Default location: $FLINT_HEADS/hltm.safetensors (FLINT_HEADS
# defaults to ./heads); override with head.hltm.checkpoint=PATH.
name: mlp
checkpoint: ${oc.env:FLINT_HEADS,heads}/hltm.safetensors
