ct = data3d('ct', smooth=True)  # E:19 decl-option: unknown option 'smooth' for data3d
dose = data3d('dose', units='gray')  # E:29 decl-option: option 'units' must be one of 'raw', 'normalized', not 'gray'
gtv = data4d('export', roi='GTV')  # E:24 decl-option: option 'roi' applies to data3d only (an ROI or a segment is a 3D structure), not data4d
cord = data3d('export', mask=True)  # E:25 decl-option: option 'mask' applies with roi= only
body = data3d('export', roi='BODY', spacing=0)  # E:45 decl-option: option 'spacing' must be a positive number of mm, not 0
ptv = data3d('export', series=2.5)  # E:31 decl-option: option 'series' must be a string or a number, not 2.5
thr = float_param(T, 0, 1, 'T')  # E:19 decl-args: arguments of float_param must be literals (numbers, strings, True or False)
k1 = float_param(1, 0, 2, 'K')
k2 = float_param(1, 0, 2, 'K')  # E:6 decl-key: key 'K' is already used by parameter 'k1'
k1 = float_param(1, 0, 2)  # E:1 duplicate: 'k1' is already defined on line 8
step = float_param(0.002, 0.01, 0.005, 'S')  # W:8 param-range: float_param range widened to [0.002, 0.01]
n = int_param(2.5, 0, 10)  # E:5 decl-args: default of int_param must be an int, not 2.5
if T > 1:
    p = float_param(1, 0, 2)  # E:5 decl-place: 'float_param' declares a parameter: write it at top level as `name = float_param(...)`
k1 = 2  # E:1 read-only: cannot assign to 'k1': a parameter (it changes from the viewer, not from the shader) is read-only
S = float_param(1, 0, 2)  # E:1 builtin-name: 'S' is the predefined name S (where the ray enters the scene box (scene units)); give the parameter another name
bad = float_param(1, 0, 2, 'KK')  # E:7 decl-key: the key of 'bad' must be one character, as in 'T', not 'KK'
x = clamp(T, lo=0, hi=1)  # E:14 keyword-arg: 'clamp' takes no keyword arguments
liver = data4d('seg.dcm', segment='Liver')  # E:27 decl-option: option 'segment' applies to data3d only (an ROI or a segment is a 3D structure), not data4d
return k1 + step + bad + x
