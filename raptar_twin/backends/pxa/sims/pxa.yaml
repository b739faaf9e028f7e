# pyvisa-sim description of the Keysight PXA N9030B command subset used by backends/pxa.py.
#
# Exact strings: pyvisa-sim matches queries literally, so this file pins the driver's wire
# format (short forms, leading colon, "\n" termination). Numeric setters accept what the driver
# sends (format_number: "%.12g"); getters answer in NR3 like the instrument.
# Differences from the real PXA / the virtual PXA (pyvisa-sim limits, by design of the tool):
#   * the trace is canned (11 points, tone at the centre point) and does not follow the settings;
#     marker 1 answers that tone's frequency and level whatever was searched or placed;
#   * :FORM:DATA? answers "ASC" (the real instrument says "ASC,8"; the driver accepts both);
#   * every rejected or unknown message queues -113 "Undefined header" (no -222/-224 split);
#   * *CLS does not clear the simulated error queue.
# Resources:
#   TCPIP0::pxa.sim::5025::SOCKET            well-behaved PXA
#   TCPIP0::pxa-malformed.sim::5025::SOCKET  same settings, answers a corrupt trace
spec: "1.1"

devices:
  pxa:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
      TCPIP INSTR:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: ":SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-113,"Undefined header"'
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,N9030B,SIM0000001,A.33.03"
      - q: "*CLS"
      - q: "*RST"
      - q: "*OPC?"
        r: "1"
      - q: ":INIT:IMM"
      - q: ":TRAC:CLE TRACE1"
      - q: ":SENS:SWE:TIME?"
        r: "+1.00000000000000E-003"
      - q: ":TRAC:DATA? TRACE1"
        r: "-7.012000000E+001,-6.988000000E+001,-7.031000000E+001,-6.954000000E+001,-6.102000000E+001,-2.778000000E+001,-6.097000000E+001,-6.991000000E+001,-7.007000000E+001,-6.979000000E+001,-7.015000000E+001"
      # marker 1 (AnalyzerSettings.power_from = "marker"): on the canned trace's tone
      - q: ":CALC:MARK1:MODE POS"
      - q: ":CALC:MARK1:TRAC 1"
      - q: ":CALC:MARK1:MAX"
      - q: ":CALC:MARK1:X 60500000000.0"
      - q: ":CALC:MARK1:X?"
        r: "+6.05000000000000E+010"
      - q: ":CALC:MARK1:Y?"
        r: "-2.77800000000000E+001"
    properties: &pxa_properties
      center_hz:
        default: 13255000000.0
        getter: {q: ":SENS:FREQ:CENT?", r: "{:.14E}"}
        setter: {q: ":SENS:FREQ:CENT {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      span_hz:
        default: 26490000000.0
        getter: {q: ":SENS:FREQ:SPAN?", r: "{:.14E}"}
        setter: {q: ":SENS:FREQ:SPAN {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      rbw_hz:
        default: 3000000.0
        getter: {q: ":SENS:BAND:RES?", r: "{:.14E}"}
        setter: {q: ":SENS:BAND:RES {:g}"}
        specs: {type: float, min: 1, max: 8e6}
      vbw_hz:
        default: 3000000.0
        getter: {q: ":SENS:BAND:VID?", r: "{:.14E}"}
        setter: {q: ":SENS:BAND:VID {:g}"}
        specs: {type: float, min: 1, max: 50e6}
      detector:
        default: NORM
        getter: {q: ":SENS:DET:TRAC1?", r: "{:s}"}
        setter: {q: ":SENS:DET:TRAC1 {:s}"}
        specs: {type: str, valid: [AVER, EAV, NEG, NORM, POS, QPE, RAV, SAMP]}
      trace_type:
        default: WRIT
        getter: {q: ":TRAC1:TYPE?", r: "{:s}"}
        setter: {q: ":TRAC1:TYPE {:s}"}
        specs: {type: str, valid: [AVER, MAXH, MINH, WRIT]}
      sweep_points:
        default: 11
        getter: {q: ":SENS:SWE:POIN?", r: "{:d}"}
        setter: {q: ":SENS:SWE:POIN {:d}"}
        specs: {type: int, min: 1, max: 100001}
      reference_level_dbm:
        default: 0.0
        getter: {q: ":DISP:WIND:TRAC:Y:RLEV?", r: "{:.14E}"}
        setter: {q: ":DISP:WIND:TRAC:Y:RLEV {:g}"}
        specs: {type: float, min: -170, max: 30}
      data_format:
        default: ASC
        getter: {q: ":FORM:DATA?", r: "{:s}"}
        setter: {q: ":FORM:DATA {:s}"}
        specs: {type: str, valid: [ASC, "REAL,32"]}
      byte_order:
        default: NORM
        getter: {q: ":FORM:BORD?", r: "{:s}"}
        setter: {q: ":FORM:BORD {:s}"}
        specs: {type: str, valid: [NORM, SWAP]}
      input_port:
        default: RF
        getter: {q: ":SENS:FEED?", r: "{:s}"}
        setter: {q: ":SENS:FEED {:s}"}
        specs: {type: str, valid: [RF, EMIX]}
      mixer_band:
        default: V
        getter: {q: ":SENS:MIX:BAND?", r: "{:s}"}
        setter: {q: ":SENS:MIX:BAND {:s}"}
        specs: {type: str, valid: [A, Q, U, V, E, W, F, D, G, Y, J]}
      hold_count:
        default: 100
        getter: {q: ":SENS:AVER:COUN?", r: "{:d}"}
        setter: {q: ":SENS:AVER:COUN {:d}"}
        specs: {type: int, min: 1, max: 10000}
      continuous_sweep:
        default: 1
        getter: {q: ":INIT:CONT?", r: "{:d}"}
        setter: {q: ":INIT:CONT {:d}"}
        specs: {type: int, valid: [0, 1]}

  pxa_malformed:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: ":SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-113,"Undefined header"'
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,N9030B,SIM0000002,A.33.03"
      - q: "*CLS"
      - q: "*OPC?"
        r: "1"
      - q: ":INIT:IMM"
      - q: ":TRAC:CLE TRACE1"
      - q: ":SENS:SWE:TIME?"
        r: "+1.00000000000000E-003"
      # a dropped byte turned one value into garbage
      - q: ":TRAC:DATA? TRACE1"
        r: "-7.012000000E+001,-6.988000000E+001,-7.031000000E+001,-6.954000000E+001,-6.102000000E+001,-2.77.8000E+001,-6.097000000E+001,-6.991000000E+001,-7.007000000E+001,-6.979000000E+001,-7.015000000E+001"
    properties: *pxa_properties

resources:
  TCPIP0::pxa.sim::5025::SOCKET:
    device: pxa
  TCPIP0::pxa-malformed.sim::5025::SOCKET:
    device: pxa_malformed
