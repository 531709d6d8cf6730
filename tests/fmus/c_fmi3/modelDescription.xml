<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="cosim_c_types3"
  instantiationToken="{6f1c3f5e-2b9a-4c1e-9d33-cosim-types3}"
  description="FMI 3.0 test FMU: Float64, Int32, Boolean, String, an array parameter"
  generationTool="cosim tests" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="cosim_c_types3" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories>
    <Category name="logStatusDiscard"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" variability="discrete" start="0"/>
    <Float64 name="y" valueReference="2" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="gains" valueReference="3" causality="parameter" variability="fixed" start="1 2 3">
      <Dimension start="3"/>
    </Float64>
    <Int32 name="n" valueReference="4" causality="parameter" variability="fixed" start="0" min="-1000" max="1000"/>
    <Boolean name="flag" valueReference="5" causality="parameter" variability="fixed" start="false"/>
    <String name="label" valueReference="6" causality="parameter" variability="fixed">
      <Start value="a"/>
    </String>
    <Int32 name="count" valueReference="7" causality="output" variability="discrete" initial="exact" start="0"/>
    <Boolean name="on" valueReference="8" causality="output" variability="discrete" initial="calculated"/>
    <Boolean name="b_in" valueReference="9" causality="input" variability="discrete" start="false"/>
    <Int32 name="i_in" valueReference="10" causality="input" variability="discrete" start="0"/>
    <Boolean name="echo_b" valueReference="11" causality="output" variability="discrete" initial="exact" start="false"/>
    <Int32 name="echo_i" valueReference="12" causality="output" variability="discrete" initial="exact" start="0"/>
    <Int32 name="label_len" valueReference="13" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="t_fail" valueReference="14" causality="parameter" variability="fixed" start="1e300"/>
    <Float64 name="t_end_sim" valueReference="15" causality="parameter" variability="fixed" start="1e300"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="11" dependencies=""/>
    <Output valueReference="12" dependencies=""/>
    <Output valueReference="13" dependencies=""/>
    <InitialUnknown valueReference="8"/>
    <InitialUnknown valueReference="13"/>
  </ModelStructure>
</fmiModelDescription>
