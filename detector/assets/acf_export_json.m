function acf_export_json(detector, path)
% ACF_EXPORT_JSON  Write a detector trained by Dollar's toolbox (acfTrain) as JSON for placed.
%
%   acf_export_json(detector, 'inria.json')
%   placectl model import-acf inria.json --out inria.model
%
% DETECTOR is the struct acfTrain returns (or load('AcfInriaDetector.mat') gives as .detector):
% fields clf (the adaBoostTrain model), opts (the detector options) and info (channel types).
% Runs in MATLAB and GNU Octave; uses only fopen/fprintf (no jsonencode), so every float32
% value is written as the exact double of the float (%.17g) and reads back bit for bit.
%
% Arrays are written as {"shape": size(X), "dtype": class, "data": X(:)'} (column-major, as
% MATLAB stores them: element k + rows*t, 0-based, is X(k+1, t+1)); scalars as numbers, strings
% as strings, structs as objects, cell arrays as lists.
fid = fopen(path, 'w');
if fid < 0
  error('acf_export_json: cannot open %s for writing', path);
end
try
  fprintf(fid, '{"clf": ');
  write_value(fid, detector.clf);
  fprintf(fid, ', "opts": ');
  write_value(fid, detector.opts);
  if isfield(detector, 'info')
    fprintf(fid, ', "info": ');
    write_value(fid, detector.info);
  end
  fprintf(fid, '}\n');
catch err
  fclose(fid);
  rethrow(err);
end
fclose(fid);
end

function write_value(fid, v)
if isstruct(v)
  if numel(v) ~= 1
    fprintf(fid, '[');
    for i = 1:numel(v)
      if i > 1, fprintf(fid, ', '); end
      write_value(fid, v(i));
    end
    fprintf(fid, ']');
    return;
  end
  names = fieldnames(v);
  fprintf(fid, '{');
  for i = 1:numel(names)
    if i > 1, fprintf(fid, ', '); end
    fprintf(fid, '"%s": ', names{i});
    write_value(fid, v.(names{i}));
  end
  fprintf(fid, '}');
elseif iscell(v)
  fprintf(fid, '[');
  for i = 1:numel(v)
    if i > 1, fprintf(fid, ', '); end
    write_value(fid, v{i});
  end
  fprintf(fid, ']');
elseif ischar(v)
  s = strrep(strrep(v(:)', '\', '\\'), '"', '\"');
  fprintf(fid, '"%s"', s);
elseif isempty(v)
  fprintf(fid, '[]');
elseif (isnumeric(v) || islogical(v)) && numel(v) == 1
  write_number(fid, double(v));
elseif isnumeric(v) || islogical(v)
  fprintf(fid, '{"shape": [%s], "dtype": "%s", "data": [', ...
          strjoin(arrayfun(@(d) sprintf('%d', d), size(v), 'UniformOutput', false), ', '), ...
          class(v));
  x = double(v(:));
  for i = 1:numel(x)
    if i > 1, fprintf(fid, ', '); end
    write_number(fid, x(i));
  end
  fprintf(fid, ']}');
else
  error('acf_export_json: cannot write a value of class %s', class(v));
end
end

function write_number(fid, x)
if isinf(x)
  % JSON has no infinity: nPos = Inf (all positives) is written as null, as the reader expects.
  fprintf(fid, 'null');
elseif isnan(x)
  error('acf_export_json: NaN in the detector');
else
  fprintf(fid, '%.17g', x);
end
end
