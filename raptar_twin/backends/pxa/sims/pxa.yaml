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
#   * *CLS does not clear the simulated error queue;
#   * QCoDeS's KeysightN9030B driver builds against it (its spellings are listed too), but matching
#     is literal, so a setting sent in two spellings (":SENS:FREQ:CENT", ":SENSe:FREQuency:CENTer")
#     has two independent simulated values, start/stop do not follow center/span, and the Swept SA
#     results (:READ/:FETC:SAN1?, a REAL,64 block of arbitrary bytes) cannot be expressed.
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
      # the Spectrum Analyzer mode as QCoDeS's KeysightN9030B driver asks for it
      - q: "*OPT?"
        r: '"544,EXM,P44"'
      - q: ":INSTrument:CATalog?"
        r: '"SA 1"'
      - q: ":CONFigure:CATalog?"
        r: '"SAN"'
      - q: "FORM REAL,64"
      - q: "FORM:BORD SWAP"
      - q: ":SENSe:SWEep:TIME?"
        r: "+1.00000000000000E-003"
      - q: ":SENS:FREQuency:TUNE:IMMediate"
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
      # QCoDeS KeysightN9030B spellings, at the X-series preset values
      mode:
        default: SA
        getter: {q: ":INSTrument:SELect?", r: "{:s}"}
        setter: {q: ":INSTrument:SELect {:s}"}
        specs: {type: str, valid: [SA]}
      measurement:
        default: SAN
        getter: {q: ":CONFigure?", r: "{:s}"}
        setter: {q: ":CONFigure:{:s}"}
        specs: {type: str, valid: [SAN]}
      continuous_sweep_long:
        default: 1
        getter: {q: ":INITiate:CONTinuous?", r: "{:d}"}
        setter: {q: ":INITiate:CONTinuous {:d}"}
        specs: {type: int, valid: [0, 1]}
      center_hz_long:
        default: 13255000000.0
        getter: {q: ":SENSe:FREQuency:CENTer?", r: "{:.14E}"}
        setter: {q: ":SENSe:FREQuency:CENTer {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      span_hz_long:
        default: 26490000000.0
        getter: {q: ":SENSe:FREQuency:SPAN?", r: "{:.14E}"}
        setter: {q: ":SENSe:FREQuency:SPAN {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      start_hz:
        default: 10000000.0
        getter: {q: ":SENSe:FREQuency:STARt?", r: "{:.14E}"}
        setter: {q: ":SENSe:FREQuency:STARt {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      stop_hz:
        default: 26500000000.0
        getter: {q: ":SENSe:FREQuency:STOP?", r: "{:.14E}"}
        setter: {q: ":SENSe:FREQuency:STOP {:g}"}
        specs: {type: float, min: 10, max: 1.1e12}
      sweep_points_long:
        default: 1001
        getter: {q: ":SENSe:SWEep:POINts?", r: "{:d}"}
        setter: {q: ":SENSe:SWEep:POINts {:d}"}
        specs: {type: int, min: 1, max: 100001}
      detector_trace:
        default: NORM
        getter: {q: ":SENS:DET:TRAC?", r: "{:s}"}
        setter: {q: ":SENS:DET:TRAC {:s}"}
        specs: {type: str, valid: [AVER, EAV, NEG, NORM, POS, QPE, RAV, SAMP]}
      attenuation_db:
        default: 10
        getter: {q: ":SENS:POW:ATT?", r: "{:d}"}
        setter: {q: ":SENS:POW:ATT {:d}"}
        specs: {type: int, valid: [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30, 32, 34, 36, 38, 40, 42, 44, 46, 48, 50, 52, 54, 56, 58, 60, 62, 64, 66, 68, 70]}
      preamp_band:
        default: LOW
        getter: {q: ":SENS:POW:GAIN:BAND?", r: "{:s}"}
        setter: {q: ":SENS:POW:GAIN:BAND {:s}"}
        specs: {type: str, valid: [LOW, FULL]}
      preamp_on:
        default: 0
        getter: {q: ":SENS:POW:GAIN:STAT?", r: "{:d}"}
        setter: {q: ":SENS:POW:GAIN:STAT {:d}"}
        specs: {type: int, valid: [0, 1]}
      average_type:
        default: LOG
        getter: {q: ":SENS:AVER:TYPE?", r: "{:s}"}
        setter: {q: ":SENS:AVER:TYPE {:s}"}
        specs: {type: str, valid: [LOG, RMS, SCAL]}
      sweep_type:
        default: SWE
        getter: {q: ":SENSe:SWEep:TYPE?", r: "{:s}"}
        setter: {q: ":SENSe:SWEep:TYPE {:s}"}
        specs: {type: str, valid: [FFT, SWE]}
      sweep_type_auto:
        default: 1
        getter: {q: ":SENSe:SWEep:TYPE:AUTO?", r: "{:d}"}
        setter: {q: ":SENSe:SWEep:TYPE:AUTO {:d}"}
        specs: {type: int, valid: [0, 1]}
      sweep_time_auto:
        default: 1
        getter: {q: ":SENSe:SWEep:TIME:AUTO?", r: "{:d}"}
        setter: {q: ":SENSe:SWEep:TIME:AUTO {:d}"}
        specs: {type: int, valid: [1]}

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
