<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="QuarterCarTest"
  guid="{6c0b8f4e-7a61-4d0f-9a55-1f1e2c3d4b01}"
  description="Quarter car (Table I of Zhang, Winner and Li) written apart from the bench: absolute heights, RK4 with a fixed internal step, tire lift-off"
  generationTool="hand-written (suspension HIL bench tests)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="quarter_car_test"
    canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"/>

  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logStatusError" description="errors: a rejected step, a failed initialization"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>

  <ModelVariables>
    <!-- 1 --><ScalarVariable name="m_body" valueReference="0" causality="parameter" variability="fixed"><Real unit="kg" start="380"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="m_wheel" valueReference="1" causality="parameter" variability="fixed"><Real unit="kg" start="31"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="c_body" valueReference="2" causality="parameter" variability="fixed"><Real unit="N/m" start="29000"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="c_tire" valueReference="3" causality="parameter" variability="fixed"><Real unit="N/m" start="228000"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="k_tire" valueReference="4" causality="parameter" variability="fixed"><Real unit="N.s/m" start="400"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="k_hard" valueReference="5" causality="parameter" variability="fixed" description="damper at 0 A"><Real unit="N.s/m" start="6000"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="k_soft" valueReference="6" causality="parameter" variability="fixed" description="damper at i_soft"><Real unit="N.s/m" start="1500"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="i_soft" valueReference="7" causality="parameter" variability="fixed"><Real unit="A" start="1.6"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="gravity" valueReference="8" causality="parameter" variability="fixed"><Real unit="m/s2" start="9.81"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="h_internal" valueReference="9" causality="parameter" variability="fixed" description="RK4 step; a communication step must be a multiple of it"><Real unit="s" start="0.00025"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="fail_at" valueReference="10" causality="parameter" variability="fixed" description="a step passing this time fails (negative: never); for tests"><Real unit="s" start="-1"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="damper_current" valueReference="20" causality="input" variability="continuous"><Real unit="A" start="0"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="road_z" valueReference="21" causality="input" variability="continuous" description="road height, up positive"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="road_v" valueReference="22" causality="input" variability="continuous" description="road vertical velocity"><Real unit="m/s" start="0"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="a_body" valueReference="30" causality="output" variability="continuous"><Real unit="m/s2"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="a_wheel" valueReference="31" causality="output" variability="continuous"><Real unit="m/s2"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="F_tire" valueReference="32" causality="output" variability="continuous" description="wheel load, static load included, >= 0"><Real unit="N"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="travel" valueReference="33" causality="output" variability="continuous" description="spring travel from static, > 0 rebound"><Real unit="m"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="v_body" valueReference="34" causality="output" variability="continuous"><Real unit="m/s"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="v_wheel" valueReference="35" causality="output" variability="continuous"><Real unit="m/s"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="v_rel" valueReference="36" causality="output" variability="continuous" description="v_body - v_wheel, > 0 rebound"><Real unit="m/s"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="F_dyn" valueReference="37" causality="output" variability="continuous" description="wheel load minus the static load"><Real unit="N"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="travel_mm" valueReference="38" causality="output" variability="continuous" description="spring travel, > 0 in compression"><Real unit="mm"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="lifted_off" valueReference="40" causality="output" variability="discrete" description="the tire carries no load"><Boolean/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
