-- wrk script for bench/: POSTs the JSON pose requests of FILE (one per line,
-- from sketchface-bench-requests), each thread cycling through all of them
-- from its own offset, so no cache can answer them; the summary line comes
-- from bench/wrk.lua. Run from the repository root.
--   wrk -s bench/wrk_pose.lua URL -- FILE [ACCEPT]
dofile("bench/wrk.lua")

local bodies, n, i = {}, 0, 0
local accept = "application/x-draco"
local counter = 0

function setup(thread)
  thread:set("offset", counter * 37)
  counter = counter + 1
end

function init(args)
  for line in io.lines(args[1]) do
    if #line > 0 then
      n = n + 1
      bodies[n] = line
    end
  end
  if args[2] then accept = args[2] end
  i = (offset or 0) % n
end

function request()
  i = i % n + 1
  return wrk.format("POST", nil, {["Content-Type"] = "application/json", ["Accept"] = accept},
                    bodies[i])
end
