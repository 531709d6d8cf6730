<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="cosim_c_dahlquist"
  guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}" description="x' = u - k x, forward Euler"
  generationTool="cosim tests" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="cosim_c_dahlquist" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="1"/>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusDiscard"/>
    <Category name="logAll"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0" unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="k" valueReference="2" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" unit="1/s"/>
    </ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="t_fail" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e300" unit="s"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
