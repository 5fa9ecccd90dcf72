# Columns count characters, not UTF-8 bytes.
dosé = T  # «dose»
x = "µ" if dosé > 1 else 0  # E:5 unsupported: a string is not part of the Shadie language
größe = dosé + S.w  # E:16 swizzle: float3 has no component 'w' (it has .x .y .z)
return größe
