--[[
rssi.lua: the RSSI payload of the cooperative-UAV trilateration planner, for an
ArduPilot vehicle (Lua scripting, tested on ArduCopter 4.7.0-dev SITL).

While the vehicle hovers at a measurement waypoint, it samples every beacon at
5 Hz of vehicle time and sends one NAMED_VALUE_FLOAT per sample
(docs/sitl.md "RSSI payload", DESIGN.md "MAVLink conventions"):

    name = "RSSI<beacon number>"   e.g. RSSI17
    value = received power, dBm
    time_boot_ms = the sample time (gcs:send_named_float stamps millis())

"Hovering at a measurement waypoint" means all of:
  * armed, and the current nav item is MAV_CMD_NAV_WAYPOINT (16) with a hold
    time (param1) > 0 s: the mission's measurement hovers;
  * the vehicle is within HOLD_RADIUS_M horizontally of that waypoint;
  * its horizontal speed is below HOLD_SPEED_M_S (it has stopped).

After each sampling instant it also sends NAMED_VALUE_INT name="RSSI_N",
value = samples sent since boot (up to and including this instant),
time_boot_ms = the instant, and repeats the latest count once a second, so a
gcs can tell whether it missed samples. ArduPilot has no gcs:send_named_int
binding, so this is encoded by hand and sent with mavlink:send_chan on every
MAVLink channel (counted from the SERIALn_PROTOCOL parameters). Set
SEND_COUNT = false to turn it off (this script cannot replay samples: it does
not answer MAV_CMD_USER_1).

Simulated receiver (SITL, and the default): the reading is the paper's eq. 1,
    P_r(d) = P0 - 10 * exponent * log10(d / d0),
with d the 3-D distance from the vehicle's own estimated position
(ahrs:get_location(), the same source as its GLOBAL_POSITION_INT) to the
beacon; distances below d0 count as d0; beacons farther than range_m are not
heard (no message). A real receiver plugs in at read_receiver_dbm() below.

Beacons file: BEACONS_FILE, looked up in the working directory's scripts/
(SITL), then APM/scripts/ (the SD card of a real vehicle). Text, one record a
line, fields separated by commas, spaces allowed; '#' starts a comment line;
blank lines are ignored:

    # first record: the radio (eq. 1) and the hearing range
    p0_dbm, d0_m, exponent, range_m
    -40.0, 1.0, 2.0, 1000.0
    # then one line per beacon:
    # number, lat_e7, lon_e7, alt_amsl_m
    1, 474012000, 85521000, 488.0

  * the first record is four numbers; a header line of names (as above) is
    allowed before it and before the beacons, and is skipped because its first
    field is not a number;
  * number: integer >= 1, the N of RSSI<N> (the target's 1-based CSV row order);
  * lat_e7, lon_e7: WGS84 degrees times 1e7, rounded to an integer. Integers,
    because ArduPilot's Lua numbers are 32-bit floats (7 digits: about 0.5 m of
    latitude) while its integers are 32-bit and hold degE7 exactly, as
    Location:lat()/lng() do;
  * alt_amsl_m: the beacon's altitude above mean sea level, metres (a float is
    fine here: 1 mm resolution below 8 km).

Install on a real vehicle (see README.md beside this file): set SCR_ENABLE=1
and SCR_HEAP_SIZE (>= 100000; 200000 is comfortable), reboot, copy rssi.lua
(and rssi_beacons.txt, if the simulated receiver is kept) to APM/scripts/ on
the SD card, reboot again; the vehicle says "rssi.lua: N beacons" at boot.
--]]

local SCRIPT = "rssi.lua"
local BEACONS_FILE = "rssi_beacons.txt"
local BEACON_DIRS = { "scripts/", "APM/scripts/", "./" }

local SAMPLE_PERIOD_MS = 200      -- 5 Hz of vehicle time
local TICK_MS = 20                -- how often the script checks (vehicle time)
local HOLD_RADIUS_M = 3.0         -- "at" the waypoint, horizontally
local HOLD_SPEED_M_S = 0.5        -- "stationary", horizontal speed
local SEND_COUNT = true           -- NAMED_VALUE_INT RSSI_N after each instant
local COUNT_REPEAT_MS = 1000      -- and again at 1 Hz, for a gcs that lost it

local MAV_CMD_NAV_WAYPOINT = 16
local MSG_NAMED_VALUE_INT = 252   -- MAVLink id of NAMED_VALUE_INT
local ALT_FRAME_ABSOLUTE = 0      -- Location alt frame: AMSL
local SEV_ERROR, SEV_INFO = 3, 6  -- MAV_SEVERITY

local radio = nil                 -- {p0_dbm, d0_m, exponent, range_m}
local beacons = {}                -- {number, loc (Location, AMSL)}
local samples_sent = 0
local next_sample_ms = nil        -- when the next sample is due; nil: not holding
local last_sample_ms = nil        -- the last sampling instant (never two close together)
local last_count_ms = -1

local function fields_of(line)
  local out = {}
  for field in line:gmatch("[^,%s]+") do
    out[#out + 1] = field
  end
  return out
end

-- Reads BEACONS_FILE; returns an error text or nil.
local function load_beacons()
  local file, path = nil, nil
  for _, dir in ipairs(BEACON_DIRS) do
    file = io.open(dir .. BEACONS_FILE, "r")
    if file then
      path = dir .. BEACONS_FILE
      break
    end
  end
  if not file then
    return "no " .. BEACONS_FILE .. " in scripts/ or APM/scripts/"
  end
  local line_no = 0
  for line in file:lines() do
    line_no = line_no + 1
    local f = fields_of(line)
    if #f > 0 and f[1]:sub(1, 1) ~= "#" and tonumber(f[1]) ~= nil then
      if radio == nil then
        local p0, d0, exponent, range = tonumber(f[1]), tonumber(f[2]), tonumber(f[3]), tonumber(f[4])
        if #f ~= 4 or not (p0 and d0 and exponent and range) or d0 <= 0 or range <= 0 then
          file:close()
          return path .. ":" .. line_no .. ": want p0_dbm,d0_m,exponent,range_m"
        end
        radio = { p0_dbm = p0, d0_m = d0, exponent = exponent, range_m = range }
      else
        local number, lat, lon, alt = math.tointeger(tonumber(f[1])), math.tointeger(tonumber(f[2])),
          math.tointeger(tonumber(f[3])), tonumber(f[4])
        if #f ~= 4 or not (number and lat and lon and alt) or number < 1 then
          file:close()
          return path .. ":" .. line_no .. ": want number,lat_e7,lon_e7,alt_amsl_m (integers but alt)"
        end
        local loc = Location()
        loc:lat(lat)
        loc:lng(lon)
        -- A fresh Location is in the ABSOLUTE frame, so alt() is AMSL cm.
        loc:alt(math.floor(alt * 100 + 0.5))
        beacons[#beacons + 1] = { number = number, loc = loc }
      end
    end
  end
  file:close()
  if radio == nil then
    return path .. ": no p0_dbm,d0_m,exponent,range_m record"
  end
  return nil
end

-- 3-D distance in metres between two ABSOLUTE-frame Locations. Horizontal
-- part: Location:get_distance, ArduPilot's flat-earth approximation (longitude
-- scaled by cos(latitude)), well under 0.1 % off below 2 km.
local function distance_3d_m(a, b)
  local horizontal_m = a:get_distance(b)
  local vertical_m = (a:alt() - b:alt()) * 0.01
  return math.sqrt(horizontal_m * horizontal_m + vertical_m * vertical_m)
end

-- THE RECEIVER. Returns the received power from `beacon` in dBm, or nil when
-- it is not heard. This simulated receiver evaluates eq. 1 from the vehicle's
-- estimated position `here` (ABSOLUTE frame). On a real vehicle, replace the
-- body with the receiver's reading for beacon.number (e.g. parse it from a
-- serial port: serial:find_serial(0) with SERIALn_PROTOCOL = 28 "Scripting",
-- or a CAN/I2C device), and return nil if the receiver has no fresh reading
-- for that beacon; everything else in this script stays as it is.
local function read_receiver_dbm(beacon, here)
  local d_m = distance_3d_m(here, beacon.loc)
  if d_m > radio.range_m then
    return nil
  end
  if d_m < radio.d0_m then
    d_m = radio.d0_m
  end
  return radio.p0_dbm - 10.0 * radio.exponent * math.log(d_m / radio.d0_m, 10)
end

-- The MAVLink channels, counted the way ArduPilot numbers them: one per serial
-- port whose SERIALn_PROTOCOL is MAVLink1 (1), MAVLink2 (2) or MAVLink high
-- latency (43), in port order. Counted, not probed: mavlink:send_chan on a
-- channel number beyond the last one crashed ArduCopter 4.7.0-dev SITL
-- (segmentation fault on channel 3 with SERIAL0..2 on MAVLink) instead of
-- returning nil as its documentation says.
local function mavlink_channel_count()
  local count = 0
  for port = 0, 9 do
    local protocol = param:get("SERIAL" .. port .. "_PROTOCOL")
    if protocol == 1 or protocol == 2 or protocol == 43 then
      count = count + 1
    end
  end
  return math.min(count, 8)
end

local channel_count = nil

-- NAMED_VALUE_INT on every MAVLink channel (there is no gcs:send_named_int).
-- Wire order: time_boot_ms uint32, value int32, name char[10].
local function send_named_int(name, value, time_ms)
  if mavlink == nil or mavlink.send_chan == nil then
    return
  end
  if channel_count == nil then
    channel_count = mavlink_channel_count()
  end
  local padded = name .. string.rep("\0", 10 - #name)
  local payload = string.pack("<I4i4c10", time_ms, value, padded)
  for chan = 0, channel_count - 1 do
    -- true: sent; false: no room in that link's buffer now (the 1 Hz repeat
    -- covers it); nil: no such channel.
    if mavlink:send_chan(chan, MSG_NAMED_VALUE_INT, payload) == nil then
      break
    end
  end
end

-- The waypoint being held, as a Location, or nil when not at a measurement hold.
local function measurement_hold(here)
  if not arming:is_armed() then
    return nil
  end
  if mission:get_current_nav_id() ~= MAV_CMD_NAV_WAYPOINT then
    return nil
  end
  local item = mission:get_item(mission:get_current_nav_index())
  if item == nil or item:command() ~= MAV_CMD_NAV_WAYPOINT or item:param1() <= 0 then
    return nil
  end
  local velocity = ahrs:get_velocity_NED()
  if velocity == nil then
    return nil
  end
  if math.sqrt(velocity:x() * velocity:x() + velocity:y() * velocity:y()) >= HOLD_SPEED_M_S then
    return nil
  end
  -- lat = lon = 0 means "here" to ArduPilot: nothing to compare with.
  if item:x() ~= 0 or item:y() ~= 0 then
    local target = Location()
    target:lat(item:x())
    target:lng(item:y())
    if here:get_distance(target) > HOLD_RADIUS_M then
      return nil
    end
  end
  return item
end

local function update()
  local now_ms = millis():toint()
  local here = ahrs:get_location()
  if here ~= nil and here:get_alt_frame() ~= ALT_FRAME_ABSOLUTE then
    -- get_location() is AMSL today; convert if that ever changes.
    if not here:change_alt_frame(ALT_FRAME_ABSOLUTE) then
      here = nil
    end
  end
  local holding = here ~= nil and measurement_hold(here) ~= nil
  if not holding then
    next_sample_ms = nil
  end
  -- A hold that flickers (speed jitter around HOLD_SPEED_M_S) restarts the
  -- grid, but must not sample again within half a period: two instants in
  -- the same millisecond would carry the same time_boot_ms, and the gcs keys
  -- samples by (vehicle, time_boot_ms, beacon).
  local too_soon = last_sample_ms ~= nil and now_ms - last_sample_ms < SAMPLE_PERIOD_MS / 2
  if holding and not too_soon and (next_sample_ms == nil or now_ms >= next_sample_ms) then
    last_sample_ms = now_ms
    -- Keep a 200 ms grid from the first sample of the hold (ticks jitter),
    -- but do not burst to catch up after a stall.
    if next_sample_ms == nil or now_ms - next_sample_ms >= SAMPLE_PERIOD_MS then
      next_sample_ms = now_ms + SAMPLE_PERIOD_MS
    else
      next_sample_ms = next_sample_ms + SAMPLE_PERIOD_MS
    end
    for _, beacon in ipairs(beacons) do
      local dbm = read_receiver_dbm(beacon, here)
      if dbm ~= nil then
        gcs:send_named_float("RSSI" .. beacon.number, dbm)
        samples_sent = samples_sent + 1
      end
    end
    if SEND_COUNT then
      send_named_int("RSSI_N", samples_sent, now_ms)
      last_count_ms = now_ms
    end
  elseif SEND_COUNT and last_count_ms >= 0 and now_ms - last_count_ms >= COUNT_REPEAT_MS then
    send_named_int("RSSI_N", samples_sent, now_ms)
    last_count_ms = now_ms
  end
end

-- An error in one tick is reported and the payload goes on a second later,
-- rather than the script dying silently in flight.
local function protected()
  local ok, result = pcall(update)
  if ok then
    return protected, TICK_MS
  end
  gcs:send_text(SEV_ERROR, SCRIPT .. ": " .. tostring(result))
  return protected, 1000
end

local err = load_beacons()
if err ~= nil then
  gcs:send_text(SEV_ERROR, SCRIPT .. ": " .. err .. "; payload off")
  return
end
gcs:send_text(SEV_INFO, SCRIPT .. ": " .. #beacons .. " beacons, range " .. radio.range_m .. " m")
return protected, TICK_MS
