# @package head.sam3
# The MLP head trained with sam3 labels. Default location: $FLINT_HEADS/sam3.safetensors (FLINT_HEADS
# defaults to ./heads); override with head.sam3.checkpoint=PATH.
name: mlp
checkpoint: ${oc.env:FLINT_HEADS,heads}/sam3.safetensors
